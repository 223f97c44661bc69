//! `peghole calibrate` (not yet implemented).

use std::process::ExitCode;

/// Flags of `peghole calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `peghole calibrate`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`peghole calibrate` is not implemented yet")
}
