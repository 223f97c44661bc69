//! `ur-io`: the wire protocols of a Universal Robots controller and its wrist force/torque
//! sensors (ATI Net F/T, the e-Series built-in sensor, Robotiq FT 300).
//!
//! The crate has two layers. The **codecs** are sans-I/O: they turn bytes into messages and
//! back, and never touch a socket or a clock, so they are unit-tested with golden byte vectors
//! and shared by the clients here and by the emulator (`peghole emulate`):
//! - [`rtde`]: RTDE (TCP 30004), packages `V v O I S P U M`, recipes and data types;
//! - [`netft`]: Net F/T RDT over UDP (49152), READCALINFO (TCP 49151), `/netftapi2.xml`;
//! - [`dashboard`]: the dashboard line protocol (TCP 29999);
//! - [`primary`]: the primary/secondary interface's version and robot-state messages
//!   (TCP 30001/30002), the subset urx reads;
//! - [`script`]: peghole's URScript control program and one-line `speedl`/`stopl`;
//! - [`robotiq`]: the Robotiq FT 300 URCap's ASCII tuple stream (TCP 63351) and its zeroing
//!   command (TCP 63350).
//!
//! [`sensor`] is the wrist F/T seam: the [`sensor::WristSensor`] trait (newest raw reading,
//! its arrival time, frame, rate, bias), with one backend per device: [`NetFtSensor`],
//! [`RobotiqSensor`] and [`sensor::RtdeFtSensor`] (the e-Series sensor's `ft_raw_wrench`).
//!
//! The **clients** (tokio) hold the sockets: [`RtdeClient`], [`NetFtClient`],
//! [`DashboardClient`] and [`ScriptClient`]. Every wait has a timeout, so a silent peer is
//! an error, never a hang. A started RTDE connection can also be handed to a control thread
//! as blocking sockets ([`RtdeClient::into_blocking`]), so each state package wakes the thread
//! that answers it without a hop through the runtime.
//!
//! All binary fields are big-endian (RTDE guide; Net F/T manual).
//!
//! ```
//! use peghole_ur_io::rtde::{ProtocolVersion, Request};
//!
//! // A v2 protocol request, byte for byte as URCL's test expects it.
//! let mut bytes = Vec::new();
//! Request::RequestProtocolVersion { version: 2 }.encode(&mut bytes);
//! assert_eq!(bytes, [0x00, 0x05, b'V', 0x00, 0x02]);
//! assert_eq!(
//!     Request::decode(&bytes, ProtocolVersion::V1),
//!     Ok(Request::RequestProtocolVersion { version: 2 })
//! );
//! ```

mod bytes;
mod client;
pub mod dashboard;
mod error;
pub mod netft;
pub mod primary;
pub mod robotiq;
pub mod rtde;
mod rtde_vars;
pub mod script;
pub mod sensor;

pub use client::{
    BlockingRtdeReader, BlockingRtdeWriter, ClientError, DashboardClient, NetFtClient, NetFtSample,
    NetFtSensor, RobotiqSensor, RtdeClient, RtdeReader, RtdeWriter, ScriptClient,
    fetch_counts_http, fetch_counts_tcp, read_line_capped,
};
pub use error::DecodeError;
pub use rtde_vars::{input_type, output_type};
