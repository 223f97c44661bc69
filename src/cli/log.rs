//! `peghole log`: inspect MCAP run logs.
//!
//! `peghole log info FILE` reads the whole file (chunk CRCs checked, every CDR and JSON message
//! decoded) and prints its channels, message counts, duration, dropped records and whether the
//! cycle indices are contiguous. Exit status: 0 when the log is complete; 2 when it is readable
//! but the check fails (records dropped, a gap in the cycle indices, no `run` metadata because
//! the logger did not finish, or counts that disagree with the summary); 1 when it cannot be
//! read (not MCAP, truncated, damaged).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use peghole_log::read::{self, LogInfo};

/// Flags of `peghole log`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: LogCommand,
}

#[derive(Debug, clap::Subcommand)]
enum LogCommand {
    /// Channels, message counts, duration, dropped records and a cycle-contiguity check.
    /// Exits 2 if the check fails.
    Info {
        /// The MCAP log.
        file: PathBuf,
        /// Print the result as JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// Runs `peghole log`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.command {
        LogCommand::Info { file, json } => {
            let info = read::info(&file).with_context(|| format!("reading {}", file.display()))?;
            if json {
                let mut value = serde_json::to_value(&info)?;
                value["problems"] = serde_json::json!(info.problems());
                println!("{}", serde_json::to_string_pretty(&value)?);
            } else {
                print!("{}", render(&info));
            }
            Ok(if info.is_complete() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(2)
            })
        }
    }
}

fn render(info: &LogInfo) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let count = |v: Option<u64>| v.map_or_else(|| "unknown".to_owned(), |v| v.to_string());
    // Writing to a String cannot fail.
    let _ = writeln!(s, "file         {}", info.path.display());
    let _ = writeln!(s, "library      {}", info.library);
    match info.time_range_ns {
        Some((a, b)) => {
            let _ = writeln!(
                s,
                "duration     {:.3} s (log time {}.{:09} .. {}.{:09} s)",
                info.duration_s,
                a / 1_000_000_000,
                a % 1_000_000_000,
                b / 1_000_000_000,
                b % 1_000_000_000
            );
        }
        None => {
            let _ = writeln!(s, "duration     no messages");
        }
    }
    let contiguity = if info.cycle_gaps.is_empty() {
        "contiguous".to_owned()
    } else {
        format!("{} gaps", info.cycle_gaps.len())
    };
    match info.cycle_range {
        Some((first, last)) => {
            let _ = writeln!(
                s,
                "cycles       {} ({first} .. {last}), {contiguity}",
                info.cycles
            );
        }
        None => {
            let _ = writeln!(s, "cycles       0");
        }
    }
    let _ = writeln!(
        s,
        "dropped      {} cycle records, {} events",
        count(info.dropped),
        count(info.dropped_events)
    );
    let _ = writeln!(
        s,
        "messages     {} in {} chunks",
        info.message_count, info.chunks
    );
    let _ = writeln!(s, "attachments  {}", info.attachments.join(", "));
    if let Some(run) = &info.run {
        for key in ["command", "version", "seed"] {
            if let Some(v) = run.get(key) {
                let _ = writeln!(s, "{key:<12} {v}");
            }
        }
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<18} {:<9} {:<45} {:>9}",
        "topic", "encoding", "schema", "messages"
    );
    for c in &info.channels {
        let schema = if c.schema_name.is_empty() {
            "(none)".to_owned()
        } else {
            format!("{} ({})", c.schema_name, c.schema_encoding)
        };
        let _ = writeln!(
            s,
            "{:<18} {:<9} {:<45} {:>9}",
            c.topic, c.message_encoding, schema, c.message_count
        );
    }
    let _ = writeln!(s);
    let problems = info.problems();
    if problems.is_empty() {
        let _ = writeln!(s, "check        OK");
    } else {
        for p in problems {
            let _ = writeln!(s, "check        FAILED: {p}");
        }
    }
    s
}
