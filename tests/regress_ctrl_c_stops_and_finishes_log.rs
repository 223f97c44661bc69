//! Ctrl-C (SIGINT) mid-insertion during `peghole insert --robot` against `peghole emulate`
//! (which runs in real time): the arm is stopped where it was, the command exits 1 naming the
//! interruption and the signal, and the run log is a complete, readable MCAP file with every
//! cycle up to the interruption and the reason the run stopped.
//!
//! It used to send SIGINT after a fixed 3 s, which on a stalled machine could land before the
//! run was under way or after it had ended; it now waits until the controller reports the tip
//! inside the bore (`signal_rig`).

mod signal_rig;

/// Its own loopback address: the peers' fixed ports must not collide with other tests.
const HOST: &str = "127.0.0.81";

#[test]
fn ctrl_c_mid_insertion_stops_the_arm_and_finishes_the_log() {
    signal_rig::signal_mid_insertion_stops_the_arm_and_finishes_the_log(HOST, "INT", "SIGINT");
}
