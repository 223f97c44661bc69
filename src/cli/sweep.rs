//! `peghole sweep` (not yet implemented).

use std::process::ExitCode;

/// Flags of `peghole sweep`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `peghole sweep`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`peghole sweep` is not implemented yet")
}
