//! `peghole insert` (not yet implemented).

use std::process::ExitCode;

/// Flags of `peghole insert`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `peghole insert`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`peghole insert` is not implemented yet")
}
