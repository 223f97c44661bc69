//! The insertion task: a pure, plant-agnostic state machine, one `step` per control cycle.
//!
//! The paper (section III-A, Fig. 5a) splits peg-in-hole into approach, orientation adjustment
//! and insertion. This machine keeps those three and adds two phases a real cell needs, a hole
//! search and a bore check, so it has five working phases and two terminal ones:
//!
//! 1. **Approach** — velocity control: the tip moves along the taught hole axis at a fixed,
//!    slow speed (the tool axis turning toward the hole axis about the tip) until the contact
//!    force at the tip crosses a threshold for a few cycles in a row. The paper does this by
//!    position control "until the peg contacts the hole's internal surface"; its Fig. 7 shows
//!    F_z overshooting to 76 N at the end of it, which is what a fast approach into a stiff
//!    contact does. Here the speed is chosen so the overshoot stays small.
//! 2. **Orientation adjustment** — the admittance controller (paper eq. 22, compliance at the
//!    peg tip) takes over, its `F_d` ramping up to the full 10 N along +z_tool: contact torques
//!    about the tip rotate the peg parallel to the hole. Whitney's quasi-static analysis
//!    (docs/contact.md §11) is why the compliance centre must be the tip: a centre far above it
//!    turns lateral contact forces into a moment that leaves the jamming parallelogram.
//! 3. **Insertion** — the same controller keeps pushing with `F_d`; the phase only changes name
//!    once the tip wrench has settled while the tip sinks, or the peg is already sliding in.
//! 4. **Search** — the tip settled on a flat surface without sinking: it is beside the hole.
//!    The peg held square, at a lighter contact force, the moment about the tip steers it to a
//!    hole its face is partly over, and an Archimedean spiral in the taught entry plane finds
//!    one it is not, until the tip drops in; then orientation adjustment again at full force.
//! 5. **Verify** — the tip reached the target depth without ever touching anything: an open
//!    bore or thin air. A sideways move until the bore wall pushes back tells them apart.
//! 6. **Recover** — the peg stalled at the rim (tipped in and caught, or resting on it): lift,
//!    square, move toward the hole, approach again (docs/insertion-cells.md).
//!
//! While the tip is at the rim, the orientation adjustment keeps the tool within
//! `rim_max_tilt_deg` of the taught axis and steers the tip by the moment about it (`rim`).
//!
//! The task ends **done** when the insertion depth reaches the target after a contact (or the
//! bore check found the wall), or **failed** with one of nine [`Failure`]s: no contact within
//! the allowed travel, a jam or a wedge (no depth progress for a while, told apart by the tip
//! wrench), the overall timeout, the controller's abort latch, a start below the taught entry,
//! a surface well above it, a search that covered its radius, or no bore wall. Every threshold
//! is a [`TaskConfig`] key.
//!
//! The task sees only what a real robot gives: the measured flange pose and the compensated
//! wrench. Depth is measured kinematically (flange pose · flange-from-tip, expressed in the
//! taught hole frame), so it includes the wrist's elastic deflection exactly as it would on the
//! robot; the insertion depth ([`TaskOutput::inserted_m`]) counts from the surface the tip met,
//! so a wrist compressed by `F_d` on a surface is not taken for progress.
//!
//! The code follows the phases: `config` holds the thresholds and the cell geometry,
//! `phase` the phase names, `outcome` what a step and a run report, `machine` the state
//! machine with the approach and the bore check, `controller` the admittance wiring of the
//! contact phases (set-point ramp, jam and settling detection), `rim` the tilt hold and the
//! steering, `search` the search and `recover` the recovery from a rim catch.

mod config;
mod controller;
mod machine;
mod outcome;
mod phase;
mod probe;
mod recover;
mod rim;
mod search;
mod stiffness;
#[cfg(test)]
mod test_support;
mod tuning;

pub use config::{TaskConfig, TaskConfigError, TaskGeometry};
pub use controller::ContactController;
pub use machine::Task;
pub use outcome::{Failure, Outcome, TaskOutput};
pub use phase::Phase;
pub use probe::{ContactStiffness, TaskNote};
pub use stiffness::{FitRejection, StiffnessFit};
pub use tuning::{AXES, LoopTiming};
