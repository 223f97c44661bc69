//! `peghole emulate` (not yet implemented).

use std::process::ExitCode;

/// Flags of `peghole emulate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `peghole emulate`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`peghole emulate` is not implemented yet")
}
