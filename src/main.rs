//! `peghole`: force-feedback peg-in-hole for UR arms with a wrist force/torque sensor.
//!
//! A thin `main`: parse flags, install the diagnostics (`cli/diagnostics.rs`), run one
//! subcommand (`cli/<subcommand>.rs`), print any error once.
//! Exit codes: 0 success, 1 any error (a wrong flag, a stop signal included), 2 a task that ran
//! and failed.

use std::io::Write as _;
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
    if let Err(e) = cli::diagnostics::init(cli.verbose, cli.quiet) {
        print_error(&e);
        return ExitCode::from(1);
    }
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            print_error(&e);
            ExitCode::from(1)
        }
    }
}

/// The error and its causes, each once (`{:#}`: every error's message leaves its source to the
/// chain), naming the stop signal if one came (its handler turned it into this error).
/// Written without `eprintln!`, which panics when stderr is gone (a closed terminal's SIGHUP).
fn print_error(e: &anyhow::Error) {
    let signal = cli::signals::received()
        .map(|name| format!(" ({name} received)"))
        .unwrap_or_default();
    let _ = writeln!(std::io::stderr(), "error: {e:#}{signal}");
}
