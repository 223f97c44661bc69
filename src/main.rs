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

/// The error, once, naming the stop signal if one came (its handler turned it into this error).
/// Written without `eprintln!`, which panics when stderr is gone (a closed terminal's SIGHUP).
fn print_error(e: &anyhow::Error) {
    let signal = cli::signals::received()
        .map(|name| format!(" ({name} received)"))
        .unwrap_or_default();
    let _ = writeln!(std::io::stderr(), "error: {}{signal}", chain_message(e));
}

/// The error and its causes joined with ": ", a cause left out when the message before it
/// already ends with it (an error that shows its source in its own message and also returns
/// it from `source()`, as `"{phase}: {source}"` variants do, would otherwise print twice).
fn chain_message(e: &anyhow::Error) -> String {
    let mut message = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !message.ends_with(&cause) {
            message.push_str(": ");
            message.push_str(&cause);
        }
    }
    message
}

#[cfg(test)]
mod tests {
    use super::chain_message;

    #[derive(Debug, thiserror::Error)]
    #[error("stream stalled")]
    struct Stall;

    /// Shows its source in its message and returns it as its source.
    #[derive(Debug, thiserror::Error)]
    #[error("lift: {source}")]
    struct Phase {
        source: Stall,
    }

    /// Returns its source without showing it.
    #[derive(Debug, thiserror::Error)]
    #[error("cannot read cal.json")]
    struct Read {
        #[source]
        cause: Stall,
    }

    #[test]
    fn each_cause_prints_once() {
        let e = anyhow::Error::new(Phase { source: Stall }).context("calibration aborted");
        assert_eq!(
            chain_message(&e),
            "calibration aborted: lift: stream stalled"
        );
        let e = anyhow::Error::new(Read { cause: Stall });
        assert_eq!(chain_message(&e), "cannot read cal.json: stream stalled");
    }
}
