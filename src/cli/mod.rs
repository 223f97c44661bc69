//! The command-line interface: one module per subcommand, each with its own `Args`.
//!
//! Exit codes: 0 success, 1 error (bad input, I/O, a fault), 2 the task ran but failed
//! (e.g. an insertion that did not reach depth).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub mod calibrate;
pub mod calibrate_sources;
pub mod diagnostics;
pub mod emulate;
mod font;
pub mod insert;
pub mod live;
pub mod log;
pub mod plot;
pub mod signals;
pub mod stability;
pub mod sweep;
pub mod teach;

/// Force-feedback peg-in-hole for Universal Robots arms with a wrist force/torque sensor (ATI Net F/T, the e-Series built-in sensor, Robotiq FT 300).
#[derive(Debug, Parser)]
#[command(name = "peghole", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// More diagnostics on stderr: -v information (RTDE text messages, robot and safety mode
    /// changes), -vv debug, -vvv trace. RUST_LOG, when set, decides instead.
    #[arg(short, long, action = clap::ArgAction::Count, global = true, conflicts_with = "quiet")]
    pub verbose: u8,
    /// Fewer diagnostics on stderr: -q errors only, -qq none. The command's report still prints.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub quiet: u8,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Calibrate the wrist F/T sensor (bias, tool weight, centroid, mounting rotation).
    Calibrate(calibrate::Args),
    /// Closed-loop stability of admittance gains against an environment stiffness.
    Stability(stability::Args),
    /// Teach the hole: write the `[cell]` table from the arm's pose with the peg in the entry.
    Teach(teach::Args),
    /// Run the peg-in-hole task (in simulation or on a robot).
    Insert(insert::Args),
    /// Monte Carlo sweep of the insertion over initial errors and friction.
    Sweep(sweep::Args),
    /// Serve the UR and Net F/T wire protocols on loopback, backed by the simulator.
    Emulate(emulate::Args),
    /// Inspect an MCAP run log.
    Log(log::Args),
    /// Plot force/torque traces from an MCAP run log.
    Plot(plot::Args),
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Calibrate(a) => calibrate::run(a),
        Command::Stability(a) => stability::run(a),
        Command::Teach(a) => teach::run(a),
        Command::Insert(a) => insert::run(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Emulate(a) => emulate::run(a),
        Command::Log(a) => log::run(a),
        Command::Plot(a) => plot::run(a),
    }
}
