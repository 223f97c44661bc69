//! `peghole stability` (not yet implemented).

use std::process::ExitCode;

/// Flags of `peghole stability`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `peghole stability`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`peghole stability` is not implemented yet")
}
