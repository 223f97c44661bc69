//! Robotiq FT 300 through its URCap: the ASCII tuple stream (TCP 63351) and the command line
//! protocol (TCP 63350), both served by the URCap on the UR controller. Sans-I/O.
//!
//! The model (docs/sensors.md says where each fact comes from and what is unverified): the
//! URCap writes one tuple per sample, about 100 Hz, `(fx , fy , fz , mx , my , mz)` in N and
//! N·m in the sensor frame, as ASCII decimal numbers separated by commas (spaces around them).
//! Whether a line terminator follows a tuple differs between descriptions, so the framer
//! ([`TupleFramer`]) frames on `(` … `)` only and allows whitespace (CR, LF, spaces, tabs)
//! between tuples. Anything else between tuples, a tuple longer than [`MAX_TUPLE_LEN`], a
//! field that is not a finite decimal number and a value beyond [`MAX_ABS_FORCE_N`] /
//! [`MAX_ABS_TORQUE_NM`] are [`DecodeError`]s: a stream that carries binary int16 counts
//! (some FT 300-S setups outside the URCap do) fails loudly instead of yielding numbers.
//!
//! Commands on 63350 are one line each; zeroing is `SET ZRO` ([`encode_set_zero`]). No reply
//! is documented, so none is expected.
//!
//! ```
//! use peghole_ur_io::robotiq::{TupleFramer, encode_tuple};
//!
//! let mut bytes = Vec::new();
//! encode_tuple(&[1.0, -2.5, 9.81, 0.01, -0.02, 0.0], &mut bytes);
//! assert_eq!(bytes, b"( 1.00 , -2.50 , 9.81 , 0.010 , -0.020 , 0.000 )");
//!
//! // A stream arrives in arbitrary pieces: the framer reassembles the tuples.
//! let mut framer = TupleFramer::new();
//! framer.push(&bytes[..10]);
//! assert_eq!(framer.next_tuple(), None);
//! framer.push(&bytes[10..]);
//! assert_eq!(framer.next_tuple(), Some(Ok([1.0, -2.5, 9.81, 0.01, -0.02, 0.0])));
//! ```

use crate::error::DecodeError;

/// The URCap's stream port on the UR controller.
pub const STREAM_PORT: u16 = 63351;
/// The URCap's command port on the UR controller.
pub const COMMAND_PORT: u16 = 63350;
/// The FT 300's nominal output rate, Hz (Robotiq's specification: 100 Hz).
pub const NOMINAL_RATE_HZ: f64 = 100.0;
/// The longest tuple accepted, bytes from `(` to `)`. Six numbers of the FT 300's range with
/// their separators take about 70 bytes; 256 leaves room for other number formats and stops a
/// peer that never closes its tuple from growing the buffer.
pub const MAX_TUPLE_LEN: usize = 256;
/// Largest plausible force component, N: ten times the FT 300's ±300 N measuring range. A
/// value beyond it is a corrupted stream, not a force.
pub const MAX_ABS_FORCE_N: f64 = 3000.0;
/// Largest plausible torque component, N·m: ten times the FT 300's ±30 N·m range.
pub const MAX_ABS_TORQUE_NM: f64 = 300.0;

/// Decodes one tuple, `(` and `)` included, surrounding whitespace allowed:
/// `(fx , fy , fz , mx , my , mz)`, N and N·m.
pub fn decode_tuple(bytes: &[u8]) -> Result<[f64; 6], DecodeError> {
    const WHAT: &str = "Robotiq FT tuple";
    let text = std::str::from_utf8(bytes).map_err(|_| DecodeError::BadText {
        what: WHAT,
        detail: "not ASCII text (a binary stream, e.g. int16 counts?)".into(),
    })?;
    let inner = text
        .trim()
        .strip_prefix('(')
        .and_then(|t| t.strip_suffix(')'))
        .ok_or_else(|| DecodeError::BadText {
            what: WHAT,
            detail: format!("not enclosed in parentheses: {:?}", clip(text)),
        })?;
    let mut out = [0.0; 6];
    let mut fields = inner.split(',');
    for (k, slot) in out.iter_mut().enumerate() {
        let field = fields.next().ok_or_else(|| DecodeError::BadText {
            what: WHAT,
            detail: format!("{k} fields, expected 6: {:?}", clip(text)),
        })?;
        let field = field.trim();
        // Plain decimal numbers only: Rust's parser would also take "inf" and "NaN".
        let plain = !field.is_empty()
            && field
                .bytes()
                .all(|b| b.is_ascii_digit() || matches!(b, b'+' | b'-' | b'.' | b'e' | b'E'));
        let value: f64 = match field.parse() {
            Ok(v) if plain => v,
            _ => {
                return Err(DecodeError::BadText {
                    what: WHAT,
                    detail: format!("field {k} is not a number: {:?}", clip(field)),
                });
            }
        };
        let limit = if k < 3 {
            MAX_ABS_FORCE_N
        } else {
            MAX_ABS_TORQUE_NM
        };
        // `plain` excludes NaN; an overflowing literal (1e400) parses to ∞ and fails here.
        if value.abs() > limit {
            let unit = if k < 3 { "N" } else { "N·m" };
            return Err(DecodeError::BadText {
                what: WHAT,
                detail: format!("field {k} = {value} {unit} is beyond ±{limit} {unit}"),
            });
        }
        *slot = value;
    }
    if fields.next().is_some() {
        return Err(DecodeError::BadText {
            what: WHAT,
            detail: format!("more than 6 fields: {:?}", clip(text)),
        });
    }
    Ok(out)
}

/// Encodes one tuple in the shape the URCap's consumers parse, with no line end: forces with
/// two decimals (0.01 N), torques with three (0.001 N·m) — the FT 300's resolution; the
/// URCap's exact digits are unverified (docs/sensors.md). For tests; the decoder takes any
/// decimal format, with or without line ends.
pub fn encode_tuple(wrench_in_sensor: &[f64; 6], out: &mut Vec<u8>) {
    let [fx, fy, fz, mx, my, mz] = *wrench_in_sensor;
    out.extend_from_slice(
        format!("( {fx:.2} , {fy:.2} , {fz:.2} , {mx:.3} , {my:.3} , {mz:.3} )").as_bytes(),
    );
}

/// The zeroing command for port 63350, with its line end.
pub fn encode_set_zero(out: &mut Vec<u8>) {
    out.extend_from_slice(b"SET ZRO\n");
}

fn clip(s: &str) -> String {
    s.chars().take(80).collect()
}

/// Reassembles tuples from a byte stream delivered in arbitrary pieces.
///
/// Feed bytes with [`push`](Self::push), take tuples with [`next_tuple`](Self::next_tuple)
/// until it returns `None`. After an error the framer resynchronises at the next `(`, so one
/// garbled tuple costs one tuple. It holds at most [`MAX_TUPLE_LEN`] bytes of a tuple in
/// progress plus what one `push` brought.
#[derive(Debug, Default)]
pub struct TupleFramer {
    buf: Vec<u8>,
}

impl TupleFramer {
    /// An empty framer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes held, not yet framed.
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// The next complete tuple, an error for bytes that are not one, or `None` when more bytes
    /// are needed.
    pub fn next_tuple(&mut self) -> Option<Result<[f64; 6], DecodeError>> {
        // Whitespace between tuples is allowed (line ends or none).
        let skip = self
            .buf
            .iter()
            .position(|b| !b.is_ascii_whitespace())
            .unwrap_or(self.buf.len());
        self.buf.drain(..skip);
        let first = *self.buf.first()?;
        if first != b'(' {
            // Garbage between tuples: drop it up to the next '(' (or all of it).
            let end = self
                .buf
                .iter()
                .position(|&b| b == b'(')
                .unwrap_or(self.buf.len());
            let dropped: Vec<u8> = self.buf.drain(..end).collect();
            return Some(Err(DecodeError::BadText {
                what: "Robotiq FT stream",
                detail: format!(
                    "{} bytes outside a tuple: {:?}",
                    dropped.len(),
                    clip(&String::from_utf8_lossy(&dropped))
                ),
            }));
        }
        let window = &self.buf[..self.buf.len().min(MAX_TUPLE_LEN)];
        match window.iter().position(|&b| b == b')') {
            Some(close) => {
                // A '(' inside the tuple means the previous one never closed: resync there.
                if let Some(open) = window[1..close].iter().position(|&b| b == b'(') {
                    let dropped = self.buf.drain(..=open).count();
                    return Some(Err(DecodeError::BadText {
                        what: "Robotiq FT stream",
                        detail: format!("tuple not closed before the next '(' ({dropped} bytes)"),
                    }));
                }
                let tuple: Vec<u8> = self.buf.drain(..=close).collect();
                Some(decode_tuple(&tuple))
            }
            None if self.buf.len() >= MAX_TUPLE_LEN => {
                // Drop the oversized start; the next '(' (if any) begins a new tuple.
                let end = self.buf[1..]
                    .iter()
                    .position(|&b| b == b'(')
                    .map_or(self.buf.len(), |p| p + 1);
                self.buf.drain(..end);
                Some(Err(DecodeError::BadText {
                    what: "Robotiq FT stream",
                    detail: format!("tuple longer than {MAX_TUPLE_LEN} bytes without ')'"),
                }))
            }
            None => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn golden_tuple_decodes_and_reencodes() {
        // The shape the URCap's consumers parse: spaces around the commas.
        let golden = b"( -1.25 , 0.03 , 12.50 , 0.125 , -0.300 , 0.007 )";
        let w = decode_tuple(golden).expect("golden tuple");
        assert_eq!(w, [-1.25, 0.03, 12.5, 0.125, -0.3, 0.007]);
        let mut out = Vec::new();
        encode_tuple(&w, &mut out);
        assert_eq!(out, golden);
        // Without spaces, with exponents, with a sign: the same kind of numbers.
        assert_eq!(
            decode_tuple(b"(1,+2,-3,4e-1,5E0,0.0)").expect("compact"),
            [1.0, 2.0, -3.0, 0.4, 5.0, 0.0]
        );
    }

    #[test]
    fn bad_tuples_are_errors_that_say_what_was_wrong() {
        for (bytes, needle) in [
            (
                &b"(1.0 , zz , 3 , 4 , 5 , 6)"[..],
                "field 1 is not a number",
            ),
            (b"(1 , 2 , 3 , 4 , 5)", "5 fields"),
            (b"(1 , 2 , 3 , 4 , 5 , 6 , 7)", "more than 6"),
            (b"1 , 2 , 3 , 4 , 5 , 6", "parentheses"),
            (b"(NaN , 2 , 3 , 4 , 5 , 6)", "field 0 is not a number"),
            (b"(1 , inf , 3 , 4 , 5 , 6)", "field 1 is not a number"),
            (b"(1 , 2 , 3001 , 4 , 5 , 6)", "beyond"),
            (b"(1 , 2 , 3 , 4 , 5 , 1e300)", "beyond"),
            (b"(1 , , 3 , 4 , 5 , 6)", "field 1"),
            (b"(\xff\xfe , 2 , 3 , 4 , 5 , 6)", "not ASCII"),
        ] {
            let e = decode_tuple(bytes).expect_err("must fail").to_string();
            assert!(
                e.contains(needle),
                "{:?}: {e}",
                String::from_utf8_lossy(bytes)
            );
        }
    }

    #[test]
    fn framer_takes_tuples_with_or_without_line_ends_and_resyncs_after_garbage() {
        let mut f = TupleFramer::new();
        f.push(b"(1,2,3,4,5,6)(7,8,9,1,2,3)\n  (1,1,1,1,1,1)\r\nxyz(2,2,2,2,2,2)");
        assert_eq!(f.next_tuple(), Some(Ok([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])));
        assert_eq!(f.next_tuple(), Some(Ok([7.0, 8.0, 9.0, 1.0, 2.0, 3.0])));
        assert_eq!(f.next_tuple(), Some(Ok([1.0; 6])));
        let e = f.next_tuple().expect("garbage").expect_err("error");
        assert!(e.to_string().contains("outside a tuple"), "{e}");
        assert_eq!(f.next_tuple(), Some(Ok([2.0; 6])));
        assert_eq!(f.next_tuple(), None);
        assert_eq!(f.buffered(), 0);

        // An unclosed tuple followed by a good one: one error, then the good one.
        f.push(b"(1,2,3(4,4,4,4,4,4)");
        assert!(f.next_tuple().expect("error").is_err());
        assert_eq!(f.next_tuple(), Some(Ok([4.0; 6])));

        // A tuple that never closes is cut at MAX_TUPLE_LEN, not buffered forever.
        f.push(b"(");
        f.push(&[b'1'; MAX_TUPLE_LEN]);
        let e = f.next_tuple().expect("oversized").expect_err("error");
        assert!(e.to_string().contains("longer than"), "{e}");
        assert!(f.buffered() < MAX_TUPLE_LEN, "{}", f.buffered());
    }

    #[test]
    fn set_zero_golden_bytes() {
        let mut out = Vec::new();
        encode_set_zero(&mut out);
        assert_eq!(out, b"SET ZRO\n");
    }
}
