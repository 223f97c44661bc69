//! ATI Net F/T: RDT over UDP (49152), the TCP command interface (49151) and the HTTP
//! configuration page, sans-I/O.
//!
//! Sources: ATI Net F/T manual 9620-05, RDT chapter; netft-cpp `protocol.cpp`, `status.cpp`,
//! `xml_config.cpp` (docs/protocols.md §6–7). All integers are big-endian.

use crate::bytes::{Reader, exact_len};
use crate::error::DecodeError;

/// The fixed first field of every RDT request.
pub const RDT_HEADER: u16 = 0x1234;
/// Bytes of an RDT request.
pub const REQUEST_LEN: usize = 8;
/// Bytes of one RDT record.
pub const RECORD_LEN: usize = 36;
/// The sensor's internal sample rate, Hz: `ft_sequence` advances by this per second.
pub const INTERNAL_RATE_HZ: u32 = 7000;

/// RDT commands (Net F/T manual, RDT command table; netft-cpp `protocol.hpp`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RdtCommand {
    /// 0x0000: stop streaming.
    Stop,
    /// 0x0002: start high-speed real-time streaming, one record per datagram.
    StartRealtime,
    /// 0x0003: start buffered streaming (N records per datagram).
    StartBuffered,
    /// 0x0004: start multi-unit streaming.
    StartMultiUnit,
    /// 0x0041: reset the threshold latch.
    ResetLatch,
    /// 0x0042: set the software bias (tare the current load).
    SetSoftwareBias,
}

impl RdtCommand {
    /// The command code.
    pub fn code(self) -> u16 {
        match self {
            RdtCommand::Stop => 0x0000,
            RdtCommand::StartRealtime => 0x0002,
            RdtCommand::StartBuffered => 0x0003,
            RdtCommand::StartMultiUnit => 0x0004,
            RdtCommand::ResetLatch => 0x0041,
            RdtCommand::SetSoftwareBias => 0x0042,
        }
    }

    /// The command for a code, if defined.
    pub fn from_code(code: u16) -> Option<Self> {
        Some(match code {
            0x0000 => RdtCommand::Stop,
            0x0002 => RdtCommand::StartRealtime,
            0x0003 => RdtCommand::StartBuffered,
            0x0004 => RdtCommand::StartMultiUnit,
            0x0041 => RdtCommand::ResetLatch,
            0x0042 => RdtCommand::SetSoftwareBias,
            _ => return None,
        })
    }

    /// Whether this command starts a stream.
    pub fn starts_stream(self) -> bool {
        matches!(
            self,
            RdtCommand::StartRealtime | RdtCommand::StartBuffered | RdtCommand::StartMultiUnit
        )
    }
}

/// An 8-byte RDT request: `u16 0x1234, u16 command, u32 sample_count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RdtRequest {
    /// What to do.
    pub command: RdtCommand,
    /// Records to send before stopping; 0 = until a stop request.
    pub sample_count: u32,
}

impl RdtRequest {
    /// Decodes one datagram, which must be exactly 8 bytes.
    pub fn decode(bytes: &[u8]) -> Result<RdtRequest, DecodeError> {
        exact_len("RDT request", bytes, REQUEST_LEN)?;
        let mut r = Reader::new(bytes, "RDT request");
        let header = r.u16()?;
        if header != RDT_HEADER {
            return Err(DecodeError::BadHeader {
                what: "RDT request",
                detail: format!("command header {header:#06x}, expected 0x1234"),
            });
        }
        let code = r.u16()?;
        let command = RdtCommand::from_code(code).ok_or(DecodeError::UnknownType {
            what: "RDT command",
            code: u32::from(code),
        })?;
        Ok(RdtRequest {
            command,
            sample_count: r.u32()?,
        })
    }

    /// Appends the 8-byte request.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&RDT_HEADER.to_be_bytes());
        out.extend_from_slice(&self.command.code().to_be_bytes());
        out.extend_from_slice(&self.sample_count.to_be_bytes());
    }
}

/// The status word of an RDT record (netft-cpp `status.cpp`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FtStatus(pub u32);

impl FtStatus {
    /// Error summary bit.
    pub const ERROR_SUMMARY: u32 = 0x8000_0000;
    /// Transducer saturation or A/D error.
    pub const SATURATION: u32 = 0x0002_0000;
    /// Monitor condition latched (a threshold warning, not an error).
    pub const MONITOR_LATCHED: u32 = 0x0001_0000;

    /// No bit set.
    pub fn is_healthy(self) -> bool {
        self.0 == 0
    }

    /// Anything but healthy or the plain "monitor condition latched" warning (`0x80010000`,
    /// `classify_status` in netft-cpp). Saturation and every error bit are faults.
    pub fn is_fault(self) -> bool {
        !(self.0 == 0 || self.0 == Self::ERROR_SUMMARY | Self::MONITOR_LATCHED)
    }

    /// The set bits, by name, for error messages.
    pub fn describe(self) -> String {
        const NAMES: [(u32, &str); 12] = [
            (0x8000_0000, "error summary"),
            (0x4000_0000, "CPU/RAM"),
            (0x2000_0000, "digital board"),
            (0x1000_0000, "analog board"),
            (0x0040_0000, "network"),
            (0x0010_0000, "RDT communication"),
            (0x0002_0000, "transducer saturation or A/D error"),
            (0x0001_0000, "monitor condition latched"),
            (0x0000_4000, "watchdog timeout"),
            (0x0000_0004, "internal temperature"),
            (0x0000_0002, "HTTP failure"),
            (0x0000_0001, "bit 0"),
        ];
        let names: Vec<&str> = NAMES
            .iter()
            .filter(|(b, _)| self.0 & b != 0)
            .map(|(_, n)| *n)
            .collect();
        if names.is_empty() {
            format!("status {:#010x}", self.0)
        } else {
            format!("status {:#010x} ({})", self.0, names.join(", "))
        }
    }
}

/// One 36-byte RDT record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RdtRecord {
    /// Position in this request's output, from 1, wrapping at 2³².
    pub rdt_sequence: u32,
    /// The sensor's internal sample counter (7000/s), never reset by requests.
    pub ft_sequence: u32,
    /// Status word.
    pub status: FtStatus,
    /// `Fx, Fy, Fz, Tx, Ty, Tz` in counts.
    pub counts: [i32; 6],
}

impl RdtRecord {
    /// Decodes exactly one record.
    pub fn decode(bytes: &[u8]) -> Result<RdtRecord, DecodeError> {
        exact_len("RDT record", bytes, RECORD_LEN)?;
        let mut r = Reader::new(bytes, "RDT record");
        let rdt_sequence = r.u32()?;
        let ft_sequence = r.u32()?;
        let status = FtStatus(r.u32()?);
        let mut counts = [0i32; 6];
        for c in &mut counts {
            *c = r.u32()? as i32;
        }
        Ok(RdtRecord {
            rdt_sequence,
            ft_sequence,
            status,
            counts,
        })
    }

    /// Decodes a datagram of one or more records (buffered mode sends N × 36 bytes).
    pub fn decode_datagram(bytes: &[u8]) -> Result<Vec<RdtRecord>, DecodeError> {
        if bytes.is_empty() || !bytes.len().is_multiple_of(RECORD_LEN) {
            return Err(DecodeError::WrongLength {
                what: "RDT datagram (a multiple of 36 bytes)",
                expected: (bytes.len() / RECORD_LEN).max(1) * RECORD_LEN,
                got: bytes.len(),
            });
        }
        bytes
            .chunks_exact(RECORD_LEN)
            .map(RdtRecord::decode)
            .collect()
    }

    /// Appends the 36-byte record.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.rdt_sequence.to_be_bytes());
        out.extend_from_slice(&self.ft_sequence.to_be_bytes());
        out.extend_from_slice(&self.status.0.to_be_bytes());
        for c in self.counts {
            out.extend_from_slice(&c.to_be_bytes());
        }
    }
}

/// Counts per force and torque unit, and the units (docs/protocols.md §7).
#[derive(Debug, Clone, PartialEq)]
pub struct CountsPerUnit {
    /// Counts per force unit (`cfgcpf`), > 0.
    pub counts_per_force: f64,
    /// Counts per torque unit (`cfgcpt`), > 0.
    pub counts_per_torque: f64,
    /// Newtons per force unit (1 for `N`).
    pub newtons_per_force_unit: f64,
    /// Newton-metres per torque unit (1 for `Nm`).
    pub newton_metres_per_torque_unit: f64,
}

impl CountsPerUnit {
    /// SI units with the given counts (the common Gamma/Mini configuration: 1e6 per N, N·m).
    pub fn si(counts_per_force: f64, counts_per_torque: f64) -> Self {
        Self {
            counts_per_force,
            counts_per_torque,
            newtons_per_force_unit: 1.0,
            newton_metres_per_torque_unit: 1.0,
        }
    }

    /// `[Fx, Fy, Fz]` in N and `[Tx, Ty, Tz]` in N·m from record counts.
    pub fn to_si(&self, counts: &[i32; 6]) -> [f64; 6] {
        let f = self.newtons_per_force_unit / self.counts_per_force;
        let t = self.newton_metres_per_torque_unit / self.counts_per_torque;
        [
            f64::from(counts[0]) * f,
            f64::from(counts[1]) * f,
            f64::from(counts[2]) * f,
            f64::from(counts[3]) * t,
            f64::from(counts[4]) * t,
            f64::from(counts[5]) * t,
        ]
    }

    /// Counts from SI values, saturating at the i32 range (a real transducer saturates long
    /// before; the emulator sets the saturation bit separately).
    pub fn from_si(&self, wrench_si: &[f64; 6]) -> [i32; 6] {
        let f = self.counts_per_force / self.newtons_per_force_unit;
        let t = self.counts_per_torque / self.newton_metres_per_torque_unit;
        let c = |x: f64| x.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        [
            c(wrench_si[0] * f),
            c(wrench_si[1] * f),
            c(wrench_si[2] * f),
            c(wrench_si[3] * t),
            c(wrench_si[4] * t),
            c(wrench_si[5] * t),
        ]
    }
}

/// Why a configuration page or calibration reply gives no usable counts per unit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A required element is missing or repeated (pynetft requires each exactly once).
    #[error("netftapi2.xml: element <{element}> appears {count} times, expected once")]
    ElementCount {
        /// The element.
        element: &'static str,
        /// How often it appears.
        count: usize,
    },
    /// A counts value that is not a positive number.
    #[error("netftapi2.xml: <{element}> = {value:?} is not a positive number")]
    BadCounts {
        /// The element.
        element: &'static str,
        /// Its text.
        value: String,
    },
    /// A unit this crate does not convert.
    #[error("unsupported {kind} unit {unit:?}")]
    UnknownUnit {
        /// "force" or "torque".
        kind: &'static str,
        /// The unit text or code.
        unit: String,
    },
    /// The HTTP reply to `GET /netftapi2.xml` is not `200`.
    #[error("GET /netftapi2.xml: {status_line:?}")]
    HttpStatus {
        /// The reply's first line (at most [`MAX_HTTP_REPLY_LEN`] bytes of it).
        status_line: String,
    },
}

/// The most bytes of an HTTP reply to `GET /netftapi2.xml` that are read: a real page is a
/// few kB, and 64 KiB is pynetft's limit too.
pub const MAX_HTTP_REPLY_LEN: usize = 64 * 1024;

/// Reads counts per unit from a whole HTTP reply to `GET /netftapi2.xml` (status line,
/// headers, body): the status must be `200`, the body is [`parse_netftapi2`]'s. Bytes past
/// [`MAX_HTTP_REPLY_LEN`] are ignored.
pub fn parse_http_reply(reply: &[u8]) -> Result<CountsPerUnit, ConfigError> {
    let reply = &reply[..reply.len().min(MAX_HTTP_REPLY_LEN)];
    let text = String::from_utf8_lossy(reply);
    let status_line = text.lines().next().unwrap_or("");
    if status_line.split_whitespace().nth(1) != Some("200") {
        return Err(ConfigError::HttpStatus {
            status_line: status_line.to_owned(),
        });
    }
    parse_netftapi2(&text)
}

fn newtons_per(unit: &str) -> Option<f64> {
    Some(match unit {
        "N" => 1.0,
        "kN" => 1000.0,
        "lbf" => 4.448_221_615_260_5,
        "klbf" => 4_448.221_615_260_5,
        "kgf" | "kg" => 9.806_65,
        "g" => 9.806_65e-3,
        _ => return None,
    })
}

fn newton_metres_per(unit: &str) -> Option<f64> {
    Some(match unit {
        "Nm" | "N-m" => 1.0,
        "Nmm" | "N-mm" => 1e-3,
        "kN-m" => 1000.0,
        "lbf-in" => 0.112_984_829_027_616_7,
        "lbf-ft" => 1.355_817_948_331_400_4,
        "kg-cm" | "kgf-cm" => 0.098_066_5,
        _ => return None,
    })
}

/// The text of the single `<element>…</element>` in `xml`.
fn single_element<'a>(xml: &'a str, element: &'static str) -> Result<&'a str, ConfigError> {
    let open = format!("<{element}>");
    let close = format!("</{element}>");
    let count = xml.matches(&open).count();
    if count != 1 {
        return Err(ConfigError::ElementCount { element, count });
    }
    let start = xml
        .find(&open)
        .map(|i| i + open.len())
        .ok_or(ConfigError::ElementCount { element, count: 0 })?;
    let end = xml[start..]
        .find(&close)
        .ok_or(ConfigError::ElementCount { element, count: 0 })?;
    Ok(xml[start..start + end].trim())
}

fn positive(element: &'static str, text: &str) -> Result<f64, ConfigError> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(ConfigError::BadCounts {
            element,
            value: text.to_string(),
        }),
    }
}

/// Reads counts per unit from the `/netftapi2.xml` page (elements `cfgcpf`, `cfgcpt`,
/// `scfgfu`, `scfgtu`, each exactly once, as netft-cpp `xml_config.cpp` requires).
pub fn parse_netftapi2(xml: &str) -> Result<CountsPerUnit, ConfigError> {
    let cpf = positive("cfgcpf", single_element(xml, "cfgcpf")?)?;
    let cpt = positive("cfgcpt", single_element(xml, "cfgcpt")?)?;
    let fu = single_element(xml, "scfgfu")?;
    let tu = single_element(xml, "scfgtu")?;
    Ok(CountsPerUnit {
        counts_per_force: cpf,
        counts_per_torque: cpt,
        newtons_per_force_unit: newtons_per(fu).ok_or_else(|| ConfigError::UnknownUnit {
            kind: "force",
            unit: fu.to_string(),
        })?,
        newton_metres_per_torque_unit: newton_metres_per(tu).ok_or_else(|| {
            ConfigError::UnknownUnit {
                kind: "torque",
                unit: tu.to_string(),
            }
        })?,
    })
}

/// What the emulator's `/netftapi2.xml` page shows.
#[derive(Debug, Clone, PartialEq)]
pub struct NetFtPage {
    /// Product name (`prodname`).
    pub product_name: String,
    /// Counts per N (`cfgcpf`).
    pub counts_per_force: u32,
    /// Counts per N·m (`cfgcpt`).
    pub counts_per_torque: u32,
    /// RDT output rate, Hz (`comrdtrate`).
    pub rdt_rate_hz: u32,
    /// Status word (`runstat`).
    pub status: FtStatus,
    /// Whether a software bias is set (`setbias`).
    pub bias_set: bool,
    /// Calibration ranges `Fx..Tz` (`cfgmr`), N and N·m.
    pub ranges: [f64; 6],
}

/// Renders the configuration page in the layout of a real box (SI units), with each element
/// pynetft requires exactly once.
pub fn render_netftapi2(page: &NetFtPage) -> String {
    let ranges: Vec<String> = page.ranges.iter().map(|r| format!("{r}")).collect();
    format!(
        "<?xml version=\"1.0\" encoding=\"ISO-8859-1\"?>\r\n<netft>\r\n\
         <prodname>{}</prodname>\r\n<cfgcalsn>FT00000</cfgcalsn>\r\n\
         <cfgcpf>{}</cfgcpf>\r\n<cfgcpt>{}</cfgcpt>\r\n\
         <scfgfu>N</scfgfu>\r\n<scfgtu>Nm</scfgtu>\r\n\
         <cfgmr>{}</cfgmr>\r\n<runstat>0x{:08X}</runstat>\r\n<runrate>{}</runrate>\r\n\
         <comrdtrate>{}</comrdtrate>\r\n<comrdtbsiz>1</comrdtbsiz>\r\n<comrdte>1</comrdte>\r\n\
         <setbias>{}</setbias>\r\n</netft>\r\n",
        page.product_name,
        page.counts_per_force,
        page.counts_per_torque,
        ranges.join(";"),
        page.status.0,
        INTERNAL_RATE_HZ,
        page.rdt_rate_hz,
        u8::from(page.bias_set),
    )
}

/// Bytes of a TCP 49151 command.
pub const TCP_COMMAND_LEN: usize = 20;
/// Bytes of a READCALINFO reply.
pub const CALINFO_REPLY_LEN: usize = 24;
/// TCP command code of READCALINFO.
pub const READCALINFO: u8 = 1;

/// The READCALINFO reply (TCP 49151): `u16 0x1234, u8 force_units, u8 torque_units,
/// u32 cpf, u32 cpt, u16 scale_factors[6]` (struct `>HBBII6H`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CalInfo {
    /// Force unit code: 1 lbf, 2 N, 3 klbf, 4 kN, 5 kg, 6 g.
    pub force_units: u8,
    /// Torque unit code: 1 lbf-in, 2 lbf-ft, 3 N-m, 4 N-mm, 5 kg-cm, 6 kN-m.
    pub torque_units: u8,
    /// Counts per force unit.
    pub counts_per_force: u32,
    /// Counts per torque unit.
    pub counts_per_torque: u32,
    /// Per-axis scale factors.
    pub scale_factors: [u16; 6],
}

/// The 20-byte READCALINFO request.
pub fn encode_readcalinfo(out: &mut Vec<u8>) {
    out.push(READCALINFO);
    out.extend_from_slice(&[0u8; TCP_COMMAND_LEN - 1]);
}

impl CalInfo {
    /// Decodes the 24-byte reply.
    pub fn decode(bytes: &[u8]) -> Result<CalInfo, DecodeError> {
        exact_len("READCALINFO reply", bytes, CALINFO_REPLY_LEN)?;
        let mut r = Reader::new(bytes, "READCALINFO reply");
        let header = r.u16()?;
        if header != RDT_HEADER {
            return Err(DecodeError::BadHeader {
                what: "READCALINFO reply",
                detail: format!("header {header:#06x}, expected 0x1234"),
            });
        }
        let force_units = r.u8()?;
        let torque_units = r.u8()?;
        let counts_per_force = r.u32()?;
        let counts_per_torque = r.u32()?;
        let mut scale_factors = [0u16; 6];
        for s in &mut scale_factors {
            *s = r.u16()?;
        }
        Ok(CalInfo {
            force_units,
            torque_units,
            counts_per_force,
            counts_per_torque,
            scale_factors,
        })
    }

    /// Appends the 24-byte reply.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&RDT_HEADER.to_be_bytes());
        out.push(self.force_units);
        out.push(self.torque_units);
        out.extend_from_slice(&self.counts_per_force.to_be_bytes());
        out.extend_from_slice(&self.counts_per_torque.to_be_bytes());
        for s in self.scale_factors {
            out.extend_from_slice(&s.to_be_bytes());
        }
    }

    /// Counts per unit in SI from the unit codes.
    pub fn counts_per_unit(&self) -> Result<CountsPerUnit, ConfigError> {
        let fu = match self.force_units {
            1 => "lbf",
            2 => "N",
            3 => "klbf",
            4 => "kN",
            5 => "kg",
            6 => "g",
            other => {
                return Err(ConfigError::UnknownUnit {
                    kind: "force",
                    unit: format!("code {other}"),
                });
            }
        };
        let tu = match self.torque_units {
            1 => "lbf-in",
            2 => "lbf-ft",
            3 => "N-m",
            4 => "N-mm",
            5 => "kg-cm",
            6 => "kN-m",
            other => {
                return Err(ConfigError::UnknownUnit {
                    kind: "torque",
                    unit: format!("code {other}"),
                });
            }
        };
        if self.counts_per_force == 0 || self.counts_per_torque == 0 {
            return Err(ConfigError::BadCounts {
                element: "counts_per_force/torque",
                value: "0".into(),
            });
        }
        Ok(CountsPerUnit {
            counts_per_force: f64::from(self.counts_per_force),
            counts_per_torque: f64::from(self.counts_per_torque),
            newtons_per_force_unit: newtons_per(fu).unwrap_or(1.0),
            newton_metres_per_torque_unit: newton_metres_per(tu).unwrap_or(1.0),
        })
    }
}

/// What one record did to the sequence tracker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SequenceEvent {
    /// The next expected record (or the first).
    InOrder,
    /// Records were skipped: `missing` of them were lost (or are late).
    Gap {
        /// Records skipped.
        missing: u32,
    },
    /// An older record arrived after a newer one (late or duplicated); drop it.
    Stale,
}

/// Tracks `rdt_sequence` across records: loss and reorder counts (a real box on a busy
/// network drops and, rarely, reorders datagrams; pynetft counts gaps and drops duplicates).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SequenceTracker {
    last: Option<u32>,
    /// Records never seen (sum of gaps; a late record later reduces nothing, it is counted as
    /// reordered too).
    pub lost: u64,
    /// Records that arrived after a newer one, or twice.
    pub reordered: u64,
    /// Records accepted in order.
    pub received: u64,
}

impl SequenceTracker {
    /// A tracker that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the last sequence number (a new start request restarts `rdt_sequence` at 1).
    pub fn restart(&mut self) {
        self.last = None;
    }

    /// Feeds one record's `rdt_sequence`. Wrapping at 2³² is handled by comparing the
    /// difference as a signed 32-bit number.
    pub fn observe(&mut self, rdt_sequence: u32) -> SequenceEvent {
        let Some(last) = self.last else {
            self.last = Some(rdt_sequence);
            self.received += 1;
            return SequenceEvent::InOrder;
        };
        let delta = rdt_sequence.wrapping_sub(last) as i32;
        if delta <= 0 {
            self.reordered += 1;
            return SequenceEvent::Stale;
        }
        self.last = Some(rdt_sequence);
        self.received += 1;
        if delta == 1 {
            SequenceEvent::InOrder
        } else {
            let missing = (delta - 1) as u32;
            self.lost += u64::from(missing);
            SequenceEvent::Gap { missing }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn golden_requests() {
        // docs/protocols.md §6.1: start infinite and bias.
        let start = [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0];
        let r = RdtRequest::decode(&start).expect("start decodes");
        assert_eq!(
            r,
            RdtRequest {
                command: RdtCommand::StartRealtime,
                sample_count: 0
            }
        );
        let mut out = Vec::new();
        r.encode(&mut out);
        assert_eq!(out, start);
        let bias = [0x12, 0x34, 0x00, 0x42, 0, 0, 0, 0];
        assert_eq!(
            RdtRequest::decode(&bias).expect("bias decodes").command,
            RdtCommand::SetSoftwareBias
        );
    }

    #[test]
    fn golden_record() {
        let bytes: Vec<u8> = [
            1u32.to_be_bytes(),
            14u32.to_be_bytes(),
            0u32.to_be_bytes(),
            1_000_000i32.to_be_bytes(),
            (-2_000_000i32).to_be_bytes(),
            0i32.to_be_bytes(),
            500_000i32.to_be_bytes(),
            0i32.to_be_bytes(),
            (-1i32).to_be_bytes(),
        ]
        .concat();
        let rec = RdtRecord::decode(&bytes).expect("36 bytes decode");
        assert_eq!(rec.counts, [1_000_000, -2_000_000, 0, 500_000, 0, -1]);
        let mut out = Vec::new();
        rec.encode(&mut out);
        assert_eq!(out, bytes);
        let si = CountsPerUnit::si(1e6, 1e6).to_si(&rec.counts);
        assert_eq!(si[0], 1.0);
        assert_eq!(si[1], -2.0);
        assert_eq!(si[3], 0.5);
    }

    #[test]
    fn malformed_datagrams() {
        assert_eq!(
            RdtRequest::decode(&[0x12, 0x34, 0, 2]),
            Err(DecodeError::Truncated {
                what: "RDT request",
                expected: 8,
                got: 4
            })
        );
        assert!(matches!(
            RdtRequest::decode(&[0x43, 0x21, 0, 2, 0, 0, 0, 0]),
            Err(DecodeError::BadHeader { .. })
        ));
        assert!(matches!(
            RdtRequest::decode(&[0x12, 0x34, 0, 9, 0, 0, 0, 0]),
            Err(DecodeError::UnknownType { code: 9, .. })
        ));
        assert!(matches!(
            RdtRecord::decode(&[0; 35]),
            Err(DecodeError::Truncated {
                expected: 36,
                got: 35,
                ..
            })
        ));
        assert!(matches!(
            RdtRecord::decode_datagram(&[0; 40]),
            Err(DecodeError::WrongLength { .. })
        ));
        assert_eq!(
            RdtRecord::decode_datagram(&[0; 72])
                .expect("two records")
                .len(),
            2
        );
    }

    #[test]
    fn status_classification() {
        assert!(!FtStatus(0).is_fault());
        assert!(
            !FtStatus(0x8001_0000).is_fault(),
            "latched monitor is a warning"
        );
        assert!(FtStatus(0x8002_0000).is_fault());
        assert!(
            FtStatus(FtStatus::SATURATION)
                .describe()
                .contains("saturation")
        );
    }

    #[test]
    fn sequence_tracking_counts_loss_and_reorder() {
        let mut t = SequenceTracker::new();
        assert_eq!(t.observe(1), SequenceEvent::InOrder);
        assert_eq!(t.observe(2), SequenceEvent::InOrder);
        assert_eq!(t.observe(5), SequenceEvent::Gap { missing: 2 });
        assert_eq!(t.observe(4), SequenceEvent::Stale);
        assert_eq!(t.observe(5), SequenceEvent::Stale);
        assert_eq!((t.lost, t.reordered, t.received), (2, 2, 3));
        let mut w = SequenceTracker::new();
        w.observe(u32::MAX);
        assert_eq!(w.observe(0), SequenceEvent::InOrder, "wraps at 2^32");
    }

    #[test]
    fn xml_page_round_trip_and_errors() {
        let page = NetFtPage {
            product_name: "Emulated Net F/T".into(),
            counts_per_force: 1_000_000,
            counts_per_torque: 1_000_000,
            rdt_rate_hz: 500,
            status: FtStatus(0),
            bias_set: false,
            ranges: [330.0, 330.0, 990.0, 30.0, 30.0, 30.0],
        };
        let cpu = parse_netftapi2(&render_netftapi2(&page)).expect("own page parses");
        assert_eq!(cpu, CountsPerUnit::si(1e6, 1e6));
        // Real sample, Gamma SI-330-30 firmware 2.2.59 (docs/protocols.md §7.1), in lbf.
        let real = "<netft><cfgcpf>1000000</cfgcpf><cfgcpt>1000000</cfgcpt><scfgfu>lbf</scfgfu><scfgtu>lbf-in</scfgtu></netft>";
        let c = parse_netftapi2(real).expect("real sample parses");
        assert!((c.to_si(&[1_000_000, 0, 0, 0, 0, 0])[0] - 4.448_221_615_260_5).abs() < 1e-12);
        assert_eq!(
            parse_netftapi2("<cfgcpf>1</cfgcpf><cfgcpf>1</cfgcpf>"),
            Err(ConfigError::ElementCount {
                element: "cfgcpf",
                count: 2
            })
        );
        assert!(matches!(
            parse_netftapi2(
                "<cfgcpf>-5</cfgcpf><cfgcpt>1</cfgcpt><scfgfu>N</scfgfu><scfgtu>Nm</scfgtu>"
            ),
            Err(ConfigError::BadCounts {
                element: "cfgcpf",
                ..
            })
        ));
    }

    #[test]
    fn calinfo_round_trip() {
        let c = CalInfo {
            force_units: 2,
            torque_units: 3,
            counts_per_force: 1_000_000,
            counts_per_torque: 1_000_000,
            scale_factors: [1; 6],
        };
        let mut out = Vec::new();
        c.encode(&mut out);
        assert_eq!(out.len(), 24);
        assert_eq!(&out[..4], &[0x12, 0x34, 2, 3]);
        assert_eq!(CalInfo::decode(&out), Ok(c));
        assert_eq!(
            c.counts_per_unit().expect("N and N-m"),
            CountsPerUnit::si(1e6, 1e6)
        );
        let mut req = Vec::new();
        encode_readcalinfo(&mut req);
        assert_eq!(req.len(), 20);
        assert_eq!(req[0], 1);
    }
}
