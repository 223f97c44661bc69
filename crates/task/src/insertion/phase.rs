//! The phases of the task and their names as logs and `--json` output spell them.

use serde::{Deserialize, Serialize};

/// The phase the task is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Moving toward the hole at the approach speed until contact.
    Approach,
    /// Admittance control rotating the peg parallel to the hole.
    OrientationAdjustment,
    /// Admittance control pushing the aligned peg in.
    Insertion,
    /// Target depth reached.
    Done,
    /// The task gave up; see [`Failure`](super::Failure).
    Failed,
    /// The tip met the surface beside the hole: a spiral in the entry plane at constant
    /// contact force until the tip drops into the hole.
    Search,
    /// The target depth was reached without any contact: a sideways move to find the bore
    /// wall before calling it inserted.
    Verify,
    /// The peg stopped at the rim: lifted, squared, moved toward the hole, then the approach
    /// again.
    Recover,
}

impl Phase {
    /// Every phase, in the order of [`Phase::index`] (the run log's `phase` field).
    pub const ALL: [Phase; 8] = [
        Phase::Approach,
        Phase::OrientationAdjustment,
        Phase::Insertion,
        Phase::Done,
        Phase::Failed,
        Phase::Search,
        Phase::Verify,
        Phase::Recover,
    ];

    /// The phase's position in [`Phase::ALL`], as the run log records it.
    pub fn index(self) -> u8 {
        self as u8
    }

    /// The names of [`Phase::ALL`], in order (the log's phase-name table).
    pub fn names() -> Vec<String> {
        Self::ALL.iter().map(|p| p.name().to_owned()).collect()
    }

    /// The phase's name as it appears in logs and `--json` output.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Approach => "approach",
            Phase::OrientationAdjustment => "orientation_adjustment",
            Phase::Insertion => "insertion",
            Phase::Done => "done",
            Phase::Failed => "failed",
            Phase::Search => "search",
            Phase::Verify => "verify",
            Phase::Recover => "recover",
        }
    }

    /// True for `Done` and `Failed`.
    pub fn is_terminal(self) -> bool {
        matches!(self, Phase::Done | Phase::Failed)
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
