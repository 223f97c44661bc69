//! peghole: the library behind the `peghole` binary. It joins the pure crates
//! (`ft-calib`, `admittance`), the simulator (`sim`), hardware I/O (`ur-io`) and the run log
//! (`peghole-log`) into commands.

pub mod calib_drive;
pub mod calib_sim;
pub mod cli;
pub mod emulate;
pub mod motion;
pub mod plant;
pub mod realtime;
pub mod robot_plant;
pub mod run;
pub mod scenario;
pub mod sim_plant;
pub mod task;
