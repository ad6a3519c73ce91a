//! Primitive readers for dlib's `serialize()` byte format (our own implementation,
//! written from the format description; no dlib code).
//!
//! * Integers are variable-length: one leading byte whose low 4 bits give the number
//!   `n` of value bytes that follow (little-endian magnitude) and whose bit 7 is the
//!   sign (set = negative). Zero is written as `01 00`.
//! * Floating point numbers (`float`, `double`) are a pair of integers `(mantissa:
//!   int64, exponent: int16)`, value = mantissa·2^exponent; exponents 32000..=32003
//!   mean +inf, -inf, NaN, NaN.
//! * `bool` is one ASCII byte `'1'` or `'0'`.
//! * `std::string` is an integer length followed by the bytes.
//! * `std::vector<T>` is an integer length followed by the elements.
//! * DNN tensors (`resizable_tensor`): integer version (2: raw little-endian IEEE
//!   `f32`; 1: each element as a dlib float), then `num_samples, k, nr, nc`.
//! * `alias_tensor`: integer version 1 then `num_samples, k, nr, nc`.

use crate::error::{DlibFormatError, FormatProblem};

/// A cursor over a dlib-serialised byte slice. Every read checks bounds.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

/// Result of the primitive readers.
pub type R<T> = std::result::Result<T, DlibFormatError>;

/// Shape of a dlib tensor: `(num_samples, k, nr, nc)`.
pub type Shape4 = [usize; 4];

/// Upper bound on any single element count we accept (guards absurd sizes before
/// allocating; the largest real tensor in the dlib models is ~6 M floats).
pub const MAX_ELEMENTS: usize = 1 << 28;

impl<'a> Reader<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Reader { data, pos: 0 }
    }

    /// Current byte offset.
    pub fn pos(&self) -> usize {
        self.pos
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// An error at the current offset.
    pub fn err(&self, problem: FormatProblem) -> DlibFormatError {
        DlibFormatError { offset: self.pos as u64, problem }
    }

    fn err_at(&self, pos: usize, problem: FormatProblem) -> DlibFormatError {
        DlibFormatError { offset: pos as u64, problem }
    }

    /// Fail with [`FormatProblem::Trailing`] unless everything was consumed.
    pub fn finish(&self) -> R<()> {
        if self.remaining() != 0 {
            return Err(self.err(FormatProblem::Trailing { count: self.remaining() }));
        }
        Ok(())
    }

    /// Next `n` raw bytes.
    pub fn bytes(&mut self, n: usize, what: &'static str) -> R<&'a [u8]> {
        if n > self.remaining() {
            return Err(self.err(FormatProblem::Truncated { what }));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// Look at the next byte without consuming it.
    pub fn peek(&self, ahead: usize) -> Option<u8> {
        self.data.get(self.pos + ahead).copied()
    }

    /// A signed integer of at most `max_bytes` value bytes.
    fn int_raw(&mut self, what: &'static str, max_bytes: usize) -> R<(bool, u64)> {
        let start = self.pos;
        let lead = *self.bytes(1, what)?.first().unwrap_or(&0);
        let n = (lead & 0x0F) as usize;
        if n > max_bytes || (lead & 0x70) != 0 {
            return Err(self.err_at(start, FormatProblem::BadInteger { what, byte: lead }));
        }
        let b = self.bytes(n, what)?;
        let mut v: u64 = 0;
        for (i, &x) in b.iter().enumerate() {
            v |= (x as u64) << (8 * i);
        }
        Ok((lead & 0x80 != 0, v))
    }

    /// A signed 64-bit integer (`long`, `int64`).
    pub fn i64(&mut self, what: &'static str) -> R<i64> {
        let start = self.pos;
        let (neg, v) = self.int_raw(what, 8)?;
        if v > i64::MAX as u64 {
            return Err(self.err_at(start, FormatProblem::OutOfRange { what, value: v as i128, limit: "int64" }));
        }
        Ok(if neg { -(v as i64) } else { v as i64 })
    }

    /// An unsigned integer (`unsigned long`, `size_t`): a set sign bit is an error.
    pub fn u64(&mut self, what: &'static str) -> R<u64> {
        let start = self.pos;
        let (neg, v) = self.int_raw(what, 8)?;
        if neg && v != 0 {
            return Err(self.err_at(start, FormatProblem::BadInteger { what, byte: self.data[start] }));
        }
        Ok(v)
    }

    /// An `int` that must lie in `lo..=hi`.
    pub fn int_in(&mut self, what: &'static str, lo: i64, hi: i64) -> R<i64> {
        let start = self.pos;
        let v = self.i64(what)?;
        if v < lo || v > hi {
            return Err(
                self.err_at(start, FormatProblem::OutOfRange { what, value: v as i128, limit: "allowed range" })
            );
        }
        Ok(v)
    }

    /// A non-negative size bounded by `max`.
    pub fn size(&mut self, what: &'static str, max: usize) -> R<usize> {
        let start = self.pos;
        let v = self.i64(what)?;
        if v < 0 || v as u64 > max as u64 {
            return Err(self.err_at(start, FormatProblem::OutOfRange { what, value: v as i128, limit: "size limit" }));
        }
        Ok(v as usize)
    }

    /// A dlib float (`float`/`double`): mantissa int64 + exponent int16.
    pub fn f64(&mut self, what: &'static str) -> R<f64> {
        let m = self.i64(what)?;
        let start = self.pos;
        let e = self.i64(what)?;
        match e {
            32000 => return Ok(f64::INFINITY),
            32001 => return Ok(f64::NEG_INFINITY),
            32002 | 32003 => return Ok(f64::NAN),
            _ => {}
        }
        if !(-32768..=32767).contains(&e) {
            return Err(
                self.err_at(start, FormatProblem::OutOfRange { what, value: e as i128, limit: "int16 exponent" })
            );
        }
        Ok(m as f64 * (2.0f64).powi(e as i32))
    }

    /// A dlib float that must be finite.
    pub fn finite(&mut self, what: &'static str) -> R<f64> {
        let start = self.pos;
        let v = self.f64(what)?;
        if !v.is_finite() {
            return Err(self.err_at(start, FormatProblem::Invalid { what, detail: format!("non-finite value {v}") }));
        }
        Ok(v)
    }

    /// A `bool` ('1' / '0').
    pub fn bool(&mut self, what: &'static str) -> R<bool> {
        let start = self.pos;
        match self.bytes(1, what)?[0] {
            b'1' => Ok(true),
            b'0' => Ok(false),
            b => Err(self.err_at(
                start,
                FormatProblem::Invalid { what, detail: format!("boolean byte {b:#04x} is neither '0' nor '1'") },
            )),
        }
    }

    /// A `std::string` (at most 4096 bytes: every string in these formats is a short tag).
    pub fn string(&mut self, what: &'static str) -> R<String> {
        let n = self.size(what, 4096)?;
        let b = self.bytes(n, what)?;
        Ok(String::from_utf8_lossy(b).into_owned())
    }

    /// Read a version string and check it is one of `allowed`.
    pub fn expect_string(&mut self, what: &'static str, allowed: &[&str]) -> R<String> {
        let start = self.pos;
        let s = self.string(what)?;
        if !allowed.contains(&s.as_str()) {
            return Err(self.err_at(start, FormatProblem::Version { what, found: s }));
        }
        Ok(s)
    }

    /// Read an integer version and check it is one of `allowed`.
    pub fn expect_version(&mut self, what: &'static str, allowed: &[i64]) -> R<i64> {
        let start = self.pos;
        let v = self.i64(what)?;
        if !allowed.contains(&v) {
            return Err(self.err_at(start, FormatProblem::Version { what, found: v.to_string() }));
        }
        Ok(v)
    }

    fn shape4(&mut self, what: &'static str) -> R<Shape4> {
        let start = self.pos;
        let mut s = [0usize; 4];
        for d in &mut s {
            *d = self.size(what, MAX_ELEMENTS)?;
        }
        let total = s.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).filter(|&t| t <= MAX_ELEMENTS);
        if total.is_none() {
            return Err(self.err_at(
                start,
                FormatProblem::OutOfRange {
                    what,
                    value: s.iter().map(|&d| d as i128).product(),
                    limit: "tensor element limit",
                },
            ));
        }
        Ok(s)
    }

    /// A DNN tensor: returns its shape and its values.
    pub fn tensor(&mut self, what: &'static str) -> R<(Shape4, Vec<f32>)> {
        let v = self.expect_version(what, &[1, 2])?;
        let shape = self.shape4(what)?;
        let n = shape.iter().product::<usize>();
        if v == 2 {
            if n.saturating_mul(4) > self.remaining() {
                return Err(self.err(FormatProblem::Truncated { what }));
            }
            let b = self.bytes(n * 4, what)?;
            let vals = b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            Ok((shape, vals))
        } else {
            // Each element takes at least 4 bytes in the dlib float coding.
            if n.saturating_mul(4) > self.remaining() {
                return Err(self.err(FormatProblem::Truncated { what }));
            }
            let mut vals = Vec::with_capacity(n);
            for _ in 0..n {
                vals.push(self.f64(what)? as f32);
            }
            Ok((shape, vals))
        }
    }

    /// An `alias_tensor` (a shape only).
    pub fn alias_tensor(&mut self, what: &'static str) -> R<Shape4> {
        self.expect_version(what, &[1])?;
        self.shape4(what)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn integers_and_floats() {
        let d = [0x01, 0x00, 0x01, 0x10, 0x81, 0x04, 0x02, 0xc0, 0x04, 0x81, 0x05];
        let mut r = Reader::new(&d);
        assert_eq!(r.i64("a").unwrap(), 0);
        assert_eq!(r.f64("b").unwrap(), 1.0);
        assert_eq!(r.i64("c").unwrap(), 1216);
        assert_eq!(r.i64("d").unwrap(), -5);
        r.finish().unwrap();
        assert!(matches!(Reader::new(&[0x09, 0, 0]).i64("x").unwrap_err().problem, FormatProblem::BadInteger { .. }));
        assert!(matches!(Reader::new(&[0x02, 0]).i64("x").unwrap_err().problem, FormatProblem::Truncated { .. }));
    }
}
