//! The bounds-checked big-endian byte reader that every binary decoder in the crate
//! (RTDE, Net F/T RDT and READCALINFO, the primary interface) is written with.
//!
//! All three protocols are big-endian (RTDE guide; Net F/T manual; UR client interface
//! document), and none of their decoders may panic on what a peer sends: a [`Reader`] turns
//! every short read into [`DecodeError::Truncated`] naming the message, so a decoder reads
//! field after field with `?` and never indexes a slice itself.

use crate::error::DecodeError;

/// A cursor over a byte slice that reads big-endian fields and fails, naming `what`, when the
/// bytes run out.
pub(crate) struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `bytes`; `what` names the message in errors.
    pub(crate) fn new(bytes: &'a [u8], what: &'static str) -> Self {
        Reader {
            bytes,
            pos: 0,
            what,
        }
    }

    /// The next `n` bytes.
    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.bytes.len() - self.pos < n {
            return Err(DecodeError::Truncated {
                what: self.what,
                expected: self.pos + n,
                got: self.bytes.len(),
            });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// Bytes not read yet.
    pub(crate) fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    pub(crate) fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take(1)?[0])
    }

    pub(crate) fn u16(&mut self) -> Result<u16, DecodeError> {
        let b = self.take(2)?;
        Ok(u16::from_be_bytes([b[0], b[1]]))
    }

    pub(crate) fn u32(&mut self) -> Result<u32, DecodeError> {
        let b = self.take(4)?;
        Ok(u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    }

    pub(crate) fn u64(&mut self) -> Result<u64, DecodeError> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_be_bytes(a))
    }

    pub(crate) fn f64(&mut self) -> Result<f64, DecodeError> {
        Ok(f64::from_bits(self.u64()?))
    }

    /// The next `n` bytes as UTF-8 text.
    pub(crate) fn string(&mut self, n: usize) -> Result<String, DecodeError> {
        let what = self.what;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec()).map_err(|e| DecodeError::BadText {
            what,
            detail: e.to_string(),
        })
    }
}

/// Checks that `bytes` is exactly `expected` long: [`DecodeError::Truncated`] when shorter,
/// [`DecodeError::WrongLength`] when longer (a body whose size the protocol fixes).
pub(crate) fn exact_len(
    what: &'static str,
    bytes: &[u8],
    expected: usize,
) -> Result<(), DecodeError> {
    if bytes.len() < expected {
        Err(DecodeError::Truncated {
            what,
            expected,
            got: bytes.len(),
        })
    } else if bytes.len() > expected {
        Err(DecodeError::WrongLength {
            what,
            expected,
            got: bytes.len(),
        })
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_big_endian_and_names_the_message_when_short() {
        let mut r = Reader::new(&[0x12, 0x34, 0x00, 0x00, 0x00, 0x05, b'h', b'i'], "test");
        assert_eq!(r.u16(), Ok(0x1234));
        assert_eq!(r.u32(), Ok(5));
        assert_eq!(r.remaining(), 2);
        assert_eq!(r.string(2).as_deref(), Ok("hi"));
        assert_eq!(
            r.u8(),
            Err(DecodeError::Truncated {
                what: "test",
                expected: 9,
                got: 8
            })
        );
    }

    #[test]
    fn exact_len_tells_short_from_long() {
        assert_eq!(exact_len("x", &[0; 3], 3), Ok(()));
        assert!(matches!(
            exact_len("x", &[0; 2], 3),
            Err(DecodeError::Truncated {
                expected: 3,
                got: 2,
                ..
            })
        ));
        assert!(matches!(
            exact_len("x", &[0; 4], 3),
            Err(DecodeError::WrongLength {
                expected: 3,
                got: 4,
                ..
            })
        ));
    }
}
