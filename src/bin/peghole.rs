//! `peghole`: force-feedback peg-in-hole for UR arms with ATI Net F/T sensors.
//!
//! A thin `main`: parse flags, run one subcommand from `peghole::cli`, print any error once.

use std::process::ExitCode;

use clap::Parser;
use peghole::cli::{Cli, run};

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
