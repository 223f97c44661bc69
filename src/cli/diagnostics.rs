//! The program's diagnostics: every `tracing` event of every thread (the robot plant's, the
//! Net F/T reader's, the emulator's) goes to stderr, readably, and — while a run log is open —
//! to that log's `/log` channel too.
//!
//! What stderr shows: warnings and errors by default; `-v` adds information (RTDE text messages,
//! robot and safety mode changes), `-vv` debug, `-vvv` trace; `-q` leaves errors only, `-qq`
//! nothing. `RUST_LOG` (the `tracing-subscriber` `EnvFilter` syntax, e.g.
//! `RUST_LOG=peghole_robot=debug`), when set, decides instead of the flags. The commands' own
//! reports are printed as before, whatever the level; stdout carries only those (and `--json`).
//!
//! What `/log` records: information and above always (the log is the run's record, whatever the
//! terminal showed), plus whatever stderr is set to show beyond that. An event is formatted only
//! when a log is attached and queued with [`LogHandle::log`], which never blocks: a full queue
//! drops the line and counts it in the log's dropped-event count. No event is emitted per
//! control cycle, so the loop's cost is unchanged.

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::sync::{Mutex, PoisonError};

use anyhow::Context as _;
use peghole_log::{Level, LogHandle};
use tracing::field::{Field, Visit};
use tracing_subscriber::filter::{EnvFilter, FilterExt, LevelFilter};
use tracing_subscriber::layer::{Context, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{Layer, Registry};

/// The run log events go to, while one is attached.
static RUN_LOG: Mutex<Option<LogHandle>> = Mutex::new(None);

/// Installs the subscriber for the whole process: call once, first thing in `main`. `verbose`
/// and `quiet` are the counts of `-v` and `-q`. An unreadable `RUST_LOG` is an error naming it.
pub fn init(verbose: u8, quiet: u8) -> anyhow::Result<()> {
    let rust_log = match std::env::var("RUST_LOG") {
        Ok(text) if !text.trim().is_empty() => Some(text),
        Ok(_) | Err(std::env::VarError::NotPresent) => None,
        Err(std::env::VarError::NotUnicode(_)) => anyhow::bail!("RUST_LOG is not valid UTF-8"),
    };
    let directives = match &rust_log {
        Some(text) => text.clone(),
        None => level_from_flags(verbose, quiet).to_string(),
    };
    let parse = || {
        EnvFilter::builder()
            .parse(&directives)
            .with_context(|| format!("RUST_LOG={directives:?} is not a valid filter"))
    };
    let stderr = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        // When stderr is gone (the terminal closed: SIGHUP), the layer would report the failed
        // write with `eprintln!`, which panics, on whichever thread emitted the event — the
        // control thread included. Lose the line instead; the run log still gets it.
        .log_internal_errors(false)
        .with_filter(parse()?);
    let run_log = RunLogLayer.with_filter(parse()?.or(LevelFilter::INFO));
    Registry::default()
        .with(stderr)
        .with(run_log)
        .try_init()
        .context("installing the diagnostics subscriber")
}

/// `-v`/`-q` to a level: warnings by default, each `-v` one level more, each `-q` one less.
fn level_from_flags(verbose: u8, quiet: u8) -> LevelFilter {
    const LEVELS: [LevelFilter; 6] = [
        LevelFilter::OFF,
        LevelFilter::ERROR,
        LevelFilter::WARN,
        LevelFilter::INFO,
        LevelFilter::DEBUG,
        LevelFilter::TRACE,
    ];
    let index = (2 + i32::from(verbose) - i32::from(quiet)).clamp(0, 5);
    LEVELS[index as usize]
}

/// Sends events to the run log while the guard lives. `None` (a run without a log) attaches
/// nothing.
pub fn attach_run_log(handle: Option<LogHandle>) -> RunLogAttachment {
    let attached = handle.is_some();
    if attached {
        *RUN_LOG.lock().unwrap_or_else(PoisonError::into_inner) = handle;
    }
    RunLogAttachment { attached }
}

/// Detaches the run log when dropped.
#[must_use = "the run log is detached when this is dropped"]
pub struct RunLogAttachment {
    attached: bool,
}

impl Drop for RunLogAttachment {
    fn drop(&mut self) {
        if self.attached {
            *RUN_LOG.lock().unwrap_or_else(PoisonError::into_inner) = None;
        }
    }
}

/// The layer that writes events to the attached run log.
struct RunLogLayer;

impl<S: tracing::Subscriber> Layer<S> for RunLogLayer {
    fn on_event(&self, event: &tracing::Event<'_>, _ctx: Context<'_, S>) {
        let slot = RUN_LOG.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(handle) = slot.as_ref() else {
            return;
        };
        let metadata = event.metadata();
        let mut line = LineVisitor::default();
        event.record(&mut line);
        let level = match *metadata.level() {
            tracing::Level::ERROR => Level::Error,
            tracing::Level::WARN => Level::Warning,
            tracing::Level::INFO => Level::Info,
            _ => Level::Debug,
        };
        handle.log(
            level,
            format!("{}: {}{}", metadata.target(), line.message, line.fields),
        );
    }
}

/// `message key=value …`, as the stderr format writes it.
#[derive(Default)]
struct LineVisitor {
    message: String,
    fields: String,
}

impl Visit for LineVisitor {
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.message.push_str(value);
        } else {
            let _ = write!(self.fields, " {}={value}", field.name());
        }
    }

    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.message, "{value:?}");
        } else {
            let _ = write!(self.fields, " {}={value:?}", field.name());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_move_the_level_from_warnings() {
        assert_eq!(level_from_flags(0, 0), LevelFilter::WARN);
        assert_eq!(level_from_flags(1, 0), LevelFilter::INFO);
        assert_eq!(level_from_flags(2, 0), LevelFilter::DEBUG);
        assert_eq!(level_from_flags(9, 0), LevelFilter::TRACE);
        assert_eq!(level_from_flags(0, 1), LevelFilter::ERROR);
        assert_eq!(level_from_flags(0, 2), LevelFilter::OFF);
        assert_eq!(level_from_flags(0, 7), LevelFilter::OFF);
    }
}
