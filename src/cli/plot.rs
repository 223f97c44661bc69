//! `peghole plot` (not yet implemented).

use std::process::ExitCode;

/// Flags of `peghole plot`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `peghole plot`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`peghole plot` is not implemented yet")
}
