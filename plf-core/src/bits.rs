//! Codes of a few bits each packed into bytes, the lowest bit of the first byte first: the
//! packing of the compact payloads (`docs/FORMAT.md`: the SH codes and codebook indices, the
//! SVD factors' codes below 8 bits).
//!
//! ```
//! use plf_core::bits::{BitReader, BitWriter};
//! let mut w = BitWriter::default();
//! for q in [5, 0, 31, 17] {
//!     w.push(q, 5);
//! }
//! let bytes = w.finish();
//! assert_eq!(bytes.len(), 3); // 20 bits
//! let mut r = BitReader::new(&bytes);
//! assert_eq!([r.take(5), r.take(5), r.take(5), r.take(5)], [5, 0, 31, 17]);
//! assert_eq!(r.rest(), 0); // the last byte's unused bits are 0
//! ```

/// Writes codes of 1 to 24 bits each, lowest bit first; the last byte's unused bits are 0.
#[derive(Debug, Default)]
pub struct BitWriter {
    bytes: Vec<u8>,
    acc: u32,
    filled: u32,
}

impl BitWriter {
    /// Append the low `bits` bits of `q`.
    ///
    /// # Panics
    /// In debug builds, when `q` does not fit in `bits` bits or `bits` is not 1 to 24.
    pub fn push(&mut self, q: u32, bits: u32) {
        debug_assert!(
            (1..=24).contains(&bits) && q >> bits == 0,
            "{q} in {bits} bits"
        );
        self.acc |= q << self.filled;
        self.filled += bits;
        while self.filled >= 8 {
            self.bytes.push(self.acc as u8);
            self.acc >>= 8;
            self.filled -= 8;
        }
    }

    /// The bytes written: the codes' bits rounded up to whole bytes.
    pub fn finish(mut self) -> Vec<u8> {
        if self.filled > 0 {
            self.bytes.push(self.acc as u8);
        }
        self.bytes
    }
}

/// Reads what [`BitWriter`] wrote. Past the end of its bytes it reads zeros: a reader checks
/// the length (codes times bits, rounded up to bytes) before it reads.
#[derive(Debug)]
pub struct BitReader<'a> {
    bytes: &'a [u8],
    at: usize,
    acc: u32,
    filled: u32,
}

impl<'a> BitReader<'a> {
    /// A reader from the first bit of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Self {
            bytes,
            at: 0,
            acc: 0,
            filled: 0,
        }
    }

    /// The next code of `bits` bits (1 to 24).
    pub fn take(&mut self, bits: u32) -> u32 {
        while self.filled < bits {
            let b = self.bytes.get(self.at).copied().unwrap_or(0);
            self.acc |= u32::from(b) << self.filled;
            self.at += 1;
            self.filled += 8;
        }
        let q = self.acc & ((1 << bits) - 1);
        self.acc >>= bits;
        self.filled -= bits;
        q
    }

    /// The bits left unread in the last byte read: 0 after the last code of a well-formed run.
    pub fn rest(&self) -> u32 {
        self.acc
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_pack_and_unpack_at_every_width() {
        for bits in [1u32, 4, 5, 6, 8, 11, 16] {
            let codes: Vec<u32> = (0..37).map(|i| (i * 7 + 3) % (1 << bits)).collect();
            let mut w = BitWriter::default();
            for &q in &codes {
                w.push(q, bits);
            }
            let bytes = w.finish();
            assert_eq!(bytes.len(), (37 * bits as usize).div_ceil(8));
            let mut r = BitReader::new(&bytes);
            let back: Vec<u32> = (0..37).map(|_| r.take(bits)).collect();
            assert_eq!(back, codes, "{bits} bits");
            assert_eq!(r.rest(), 0);
        }
    }
}
