//! A little-endian binary encoding for shard payloads: integers as 8 bytes, `f64` as its
//! 8-byte IEEE bit pattern (so every value, NaN payloads and -0.0 included, comes back bit
//! for bit), strings and vectors with an 8-byte length first. No field names: the shard's
//! header says what the payload holds and its format version says how.

use nalgebra::Point3;

/// Why a payload could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DecodeError(pub String);

/// The bytes of a payload being decoded, read front to back.
pub struct Reader<'a> {
    bytes: &'a [u8],
}

impl<'a> Reader<'a> {
    /// A reader over `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes }
    }

    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.bytes.len()
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if n > self.bytes.len() {
            return Err(DecodeError(format!(
                "ends {} bytes early",
                n - self.bytes.len()
            )));
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Ok(head)
    }

    fn u64(&mut self) -> Result<u64, DecodeError> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    /// A length, which cannot exceed the bytes left (every element takes at least one), so a
    /// damaged length fails here instead of asking for an impossible allocation.
    fn len(&mut self) -> Result<usize, DecodeError> {
        let n = self.u64()?;
        if n > self.bytes.len() as u64 {
            return Err(DecodeError(format!(
                "holds a length of {n}, beyond the {} bytes left",
                self.bytes.len()
            )));
        }
        Ok(n as usize)
    }
}

/// A value that goes into a payload and comes back identical.
pub trait Codec: Sized {
    /// Appends the value's bytes to `out`.
    fn put(&self, out: &mut Vec<u8>);
    /// Reads a value written by [`Codec::put`].
    fn take(r: &mut Reader) -> Result<Self, DecodeError>;
}

impl Codec for u64 {
    fn put(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn take(r: &mut Reader) -> Result<Self, DecodeError> {
        r.u64()
    }
}

impl Codec for usize {
    fn put(&self, out: &mut Vec<u8>) {
        (*self as u64).put(out);
    }
    fn take(r: &mut Reader) -> Result<Self, DecodeError> {
        let v = r.u64()?;
        usize::try_from(v)
            .map_err(|_| DecodeError(format!("holds {v}, too large a count for this machine")))
    }
}

impl Codec for f64 {
    fn put(&self, out: &mut Vec<u8>) {
        self.to_bits().put(out);
    }
    fn take(r: &mut Reader) -> Result<Self, DecodeError> {
        Ok(f64::from_bits(r.u64()?))
    }
}

impl Codec for u8 {
    fn put(&self, out: &mut Vec<u8>) {
        out.push(*self);
    }
    fn take(r: &mut Reader) -> Result<Self, DecodeError> {
        Ok(r.take(1)?[0])
    }
}

impl Codec for bool {
    fn put(&self, out: &mut Vec<u8>) {
        out.push(u8::from(*self));
    }
    fn take(r: &mut Reader) -> Result<Self, DecodeError> {
        match r.take(1)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(DecodeError(format!("holds {b} where a boolean belongs"))),
        }
    }
}

impl Codec for String {
    fn put(&self, out: &mut Vec<u8>) {
        self.len().put(out);
        out.extend_from_slice(self.as_bytes());
    }
    fn take(r: &mut Reader) -> Result<Self, DecodeError> {
        let n = r.len()?;
        String::from_utf8(r.take(n)?.to_vec())
            .map_err(|_| DecodeError("holds a string that is not UTF-8".into()))
    }
}

impl<T: Codec> Codec for Vec<T> {
    fn put(&self, out: &mut Vec<u8>) {
        self.len().put(out);
        for v in self {
            v.put(out);
        }
    }
    fn take(r: &mut Reader) -> Result<Self, DecodeError> {
        let n = r.len()?;
        (0..n).map(|_| T::take(r)).collect()
    }
}

impl<const N: usize> Codec for [f64; N] {
    fn put(&self, out: &mut Vec<u8>) {
        for v in self {
            v.put(out);
        }
    }
    fn take(r: &mut Reader) -> Result<Self, DecodeError> {
        let mut a = [0.0; N];
        for v in &mut a {
            *v = f64::take(r)?;
        }
        Ok(a)
    }
}

impl Codec for Point3<f64> {
    fn put(&self, out: &mut Vec<u8>) {
        [self.x, self.y, self.z].put(out);
    }
    fn take(r: &mut Reader) -> Result<Self, DecodeError> {
        let [x, y, z] = <[f64; 3]>::take(r)?;
        Ok(Point3::new(x, y, z))
    }
}

/// Tuples field by field.
macro_rules! tuple_codec {
    ($($t:ident),+) => {
        impl<$($t: Codec),+> Codec for ($($t,)+) {
            #[allow(non_snake_case)]
            fn put(&self, out: &mut Vec<u8>) {
                let ($($t,)+) = self;
                $($t.put(out);)+
            }
            fn take(r: &mut Reader) -> Result<Self, DecodeError> {
                Ok(($($t::take(r)?,)+))
            }
        }
    };
}
tuple_codec!(A, B);
tuple_codec!(A, B, C);
tuple_codec!(A, B, C, D, E, F);

/// `value` encoded.
pub fn encode<T: Codec>(value: &T) -> Vec<u8> {
    let mut out = Vec::new();
    value.put(&mut out);
    out
}

/// A value decoded from all of `bytes` (bytes left over are an error: the payload is not
/// what its header says).
pub fn decode<T: Codec>(bytes: &[u8]) -> Result<T, DecodeError> {
    let mut r = Reader::new(bytes);
    let v = T::take(&mut r)?;
    if r.remaining() > 0 {
        return Err(DecodeError(format!(
            "holds {} bytes after the last value",
            r.remaining()
        )));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A value, named pairs and a flag: nesting of every kind the payloads use.
    type Row = (f64, Vec<(String, usize)>, bool);

    #[test]
    fn values_come_back_bit_for_bit() {
        let odd = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE / 3.0, // subnormal
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::from_bits(0x7ff8_0000_dead_beef), // a NaN with a payload
            0.1 + 0.2,
            std::f64::consts::PI,
        ];
        let v: Vec<Row> = odd
            .iter()
            .enumerate()
            .map(|(k, &x)| (x, vec![(format!("é{k}"), k)], k % 2 == 0))
            .collect();
        let bytes = encode(&v);
        let back: Vec<Row> = decode(&bytes).unwrap();
        for (a, b) in v.iter().zip(&back) {
            assert_eq!(a.0.to_bits(), b.0.to_bits());
            assert_eq!((&a.1, a.2), (&b.1, b.2));
        }
        assert_eq!(encode(&back), bytes);
    }

    #[test]
    fn short_long_and_damaged_payloads_are_refused() {
        let bytes = encode(&vec![1.0f64, 2.0, 3.0]);
        for cut in 0..bytes.len() {
            assert!(decode::<Vec<f64>>(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        let mut long = bytes.clone();
        long.push(0);
        assert!(
            decode::<Vec<f64>>(&long)
                .unwrap_err()
                .0
                .contains("after the last value")
        );
        // A length far beyond the data fails before allocating.
        let mut huge = bytes.clone();
        huge[..8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(
            decode::<Vec<f64>>(&huge)
                .unwrap_err()
                .0
                .contains("beyond the")
        );
        assert!(decode::<bool>(&[2]).is_err());
    }
}
