//! `peghole log` (not yet implemented).

use std::process::ExitCode;

/// Flags of `peghole log`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `peghole log`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`peghole log` is not implemented yet")
}
