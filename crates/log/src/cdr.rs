//! `geometry_msgs/msg/WrenchStamped` in plain CDR (XCDR1 little-endian), hand-rolled: the
//! layout is fixed and small, see docs/logging.md §5.1.

/// Schema name: the ROS 2 type, which rosbag2 uses to find type support.
pub const WRENCH_STAMPED_SCHEMA_NAME: &str = "geometry_msgs/msg/WrenchStamped";

/// The `ros2msg` schema text: the top-level definition, then each dependency after a line of 80
/// `=` (MCAP registry; rosbag2 `docs/message_definition_encoding.md`).
pub const WRENCH_STAMPED_SCHEMA_TEXT: &str = "\
std_msgs/Header header
geometry_msgs/Wrench wrench
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Wrench
geometry_msgs/Vector3 force
geometry_msgs/Vector3 torque
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// CDR_LE encapsulation header (representation id 0x0001, options 0).
const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

const NS_PER_S: u64 = 1_000_000_000;

/// Appends a `WrenchStamped` to `out`: stamp `stamp_ns` (ns since the epoch), `frame_id`, and
/// `wrench` `[fx, fy, fz, tx, ty, tz]`.
///
/// `header.stamp.sec` is an `int32`; stamps past 2038 saturate.
pub fn encode_wrench_stamped(stamp_ns: u64, frame_id: &str, wrench: &[f64; 6], out: &mut Vec<u8>) {
    let start = out.len();
    out.extend_from_slice(&CDR_LE_HEADER);
    let sec = i32::try_from(stamp_ns / NS_PER_S).unwrap_or(i32::MAX);
    let nanosec = (stamp_ns % NS_PER_S) as u32; // < 1e9 fits
    out.extend_from_slice(&sec.to_le_bytes());
    out.extend_from_slice(&nanosec.to_le_bytes());
    // CDR strings: u32 length including the terminating NUL, the bytes, the NUL.
    let len = u32::try_from(frame_id.len() + 1).unwrap_or(u32::MAX);
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(frame_id.as_bytes());
    out.push(0);
    // f64 fields align to 8, measured from the byte after the encapsulation header.
    while !(out.len() - start - CDR_LE_HEADER.len()).is_multiple_of(8) {
        out.push(0);
    }
    for v in wrench {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// A decoded `WrenchStamped`.
#[derive(Debug, Clone, PartialEq)]
pub struct WrenchStamped {
    /// `header.stamp` in ns since the epoch.
    pub stamp_ns: u64,
    /// `header.frame_id`.
    pub frame_id: String,
    /// `[fx, fy, fz, tx, ty, tz]`.
    pub wrench: [f64; 6],
}

/// Why a CDR `WrenchStamped` could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CdrError {
    /// The message ended before the field at `offset`.
    #[error("CDR message ended at byte {len}, before `{field}` at byte {offset}")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Its byte offset.
        offset: usize,
        /// The message length.
        len: usize,
    },
    /// The encapsulation header is not CDR_LE.
    #[error("CDR encapsulation header {found:02x?} is not CDR_LE 00 01 00 00")]
    BadEncapsulation {
        /// The four header bytes.
        found: [u8; 4],
    },
    /// `frame_id` is not a NUL-terminated UTF-8 string.
    #[error("CDR frame_id is not a NUL-terminated UTF-8 string")]
    BadString,
    /// `header.stamp.sec` is negative.
    #[error("CDR header.stamp.sec = {sec} is before the epoch")]
    NegativeStamp {
        /// The decoded seconds.
        sec: i32,
    },
    /// Bytes left over after the last field.
    #[error("CDR message has {extra} bytes after the last field")]
    TrailingBytes {
        /// How many.
        extra: usize,
    },
}

/// Decodes what [`encode_wrench_stamped`] writes (any CDR_LE `WrenchStamped`).
pub fn decode_wrench_stamped(bytes: &[u8]) -> Result<WrenchStamped, CdrError> {
    let mut r = Reader { bytes, pos: 0 };
    let header: [u8; 4] = r.take("encapsulation", 4)?.try_into().unwrap_or([0; 4]);
    if header != CDR_LE_HEADER {
        return Err(CdrError::BadEncapsulation { found: header });
    }
    let sec = i32::from_le_bytes(r.array("header.stamp.sec")?);
    let nanosec = u32::from_le_bytes(r.array("header.stamp.nanosec")?);
    let len = u32::from_le_bytes(r.array("header.frame_id length")?) as usize;
    let raw = r.take("header.frame_id", len)?;
    let frame_id = match raw.split_last() {
        Some((0, text)) => std::str::from_utf8(text).map_err(|_| CdrError::BadString)?,
        _ => return Err(CdrError::BadString),
    };
    while !(r.pos - CDR_LE_HEADER.len()).is_multiple_of(8) {
        r.take("padding", 1)?;
    }
    let mut wrench = [0.0; 6];
    for (i, w) in wrench.iter_mut().enumerate() {
        const NAMES: [&str; 6] = [
            "wrench.force.x",
            "wrench.force.y",
            "wrench.force.z",
            "wrench.torque.x",
            "wrench.torque.y",
            "wrench.torque.z",
        ];
        *w = f64::from_le_bytes(r.array(NAMES[i])?);
    }
    if r.pos != bytes.len() {
        return Err(CdrError::TrailingBytes {
            extra: bytes.len() - r.pos,
        });
    }
    let sec = u64::try_from(sec).map_err(|_| CdrError::NegativeStamp { sec })?;
    Ok(WrenchStamped {
        stamp_ns: sec * NS_PER_S + u64::from(nanosec),
        frame_id: frame_id.to_owned(),
        wrench,
    })
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, field: &'static str, n: usize) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        let end = end.ok_or(CdrError::Truncated {
            field,
            offset: self.pos,
            len: self.bytes.len(),
        })?;
        let s = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        let s = self.take(field, N)?;
        let mut a = [0; N];
        a.copy_from_slice(s);
        Ok(a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Golden vector of docs/logging.md §5.1 (what `cdr 0.2.4` and Python
    /// `mcap_ros2` produce): stamp 0, force (0.1, −0.2, −5.0), torque (0.01, 0.02, 0.0).
    const GOLDEN: [u8; 76] = [
        0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x0a, 0x00, 0x00,
        0x00, 0x66, 0x74, 0x5f, 0x73, 0x65, 0x6e, 0x73, 0x6f, 0x72, 0x00, 0x00, 0x00, 0x9a, 0x99,
        0x99, 0x99, 0x99, 0x99, 0xb9, 0x3f, 0x9a, 0x99, 0x99, 0x99, 0x99, 0x99, 0xc9, 0xbf, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x14, 0xc0, 0x7b, 0x14, 0xae, 0x47, 0xe1, 0x7a, 0x84, 0x3f,
        0x7b, 0x14, 0xae, 0x47, 0xe1, 0x7a, 0x94, 0x3f, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00,
    ];
    const GOLDEN_WRENCH: [f64; 6] = [0.1, -0.2, -5.0, 0.01, 0.02, 0.0];

    #[test]
    fn encodes_the_golden_vector() {
        let mut out = Vec::new();
        encode_wrench_stamped(0, "ft_sensor", &GOLDEN_WRENCH, &mut out);
        assert_eq!(out, GOLDEN);
    }

    #[test]
    fn decodes_the_golden_vector_and_reencodes_it() {
        let msg = decode_wrench_stamped(&GOLDEN).unwrap();
        assert_eq!(msg.stamp_ns, 0);
        assert_eq!(msg.frame_id, "ft_sensor");
        assert_eq!(msg.wrench, GOLDEN_WRENCH);
        let mut out = Vec::new();
        encode_wrench_stamped(msg.stamp_ns, &msg.frame_id, &msg.wrench, &mut out);
        assert_eq!(out, GOLDEN);
    }

    #[test]
    fn stamp_splits_into_sec_and_nanosec() {
        let mut out = Vec::new();
        let stamp_ns = 1_765_500_000_123_456_789;
        encode_wrench_stamped(stamp_ns, "ft_sensor", &[1.0; 6], &mut out);
        assert_eq!(out[4..8], 1_765_500_000_i32.to_le_bytes());
        assert_eq!(out[8..12], 123_456_789_u32.to_le_bytes());
        assert_eq!(decode_wrench_stamped(&out).unwrap().stamp_ns, stamp_ns);
    }

    #[test]
    fn padding_follows_the_frame_id_length() {
        // L = 7: 13 + 7 = 20 bytes after the header, padded to 24; L = 11: 24, no padding.
        for (frame, len) in [("flange1", 76), ("ft_sensor_1", 76), ("tip", 68)] {
            let mut out = Vec::new();
            encode_wrench_stamped(5, frame, &[2.0; 6], &mut out);
            assert_eq!(out.len(), len, "frame_id {frame:?}");
            let back = decode_wrench_stamped(&out).unwrap();
            assert_eq!((back.frame_id.as_str(), back.wrench), (frame, [2.0; 6]));
        }
    }

    #[test]
    fn rejects_truncated_and_foreign_bytes() {
        assert!(matches!(
            decode_wrench_stamped(&GOLDEN[..70]),
            Err(CdrError::Truncated {
                field: "wrench.torque.z",
                ..
            })
        ));
        let mut big_endian = GOLDEN;
        big_endian[1] = 0x00;
        assert!(matches!(
            decode_wrench_stamped(&big_endian),
            Err(CdrError::BadEncapsulation { .. })
        ));
        let mut long = GOLDEN.to_vec();
        long.push(0);
        assert_eq!(
            decode_wrench_stamped(&long),
            Err(CdrError::TrailingBytes { extra: 1 })
        );
    }
}
