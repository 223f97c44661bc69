//! `peghole`: force-feedback peg-in-hole for UR arms with ATI Net F/T sensors.
//!
//! A thin `main`: parse flags, run one subcommand (`cli/<subcommand>.rs`), print any error once.
//! Exit codes: 0 success, 1 any error (a wrong flag included), 2 a task that ran and failed.

use std::process::ExitCode;

use clap::Parser;

mod cli;

use cli::{Cli, run};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // `--help` and `--version` land here too and are not errors. A usage error exits 1,
            // not clap's 2: exit 2 means "the task ran and failed" for every peghole command.
            let usage_error = e.use_stderr();
            let _ = e.print();
            return if usage_error {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
