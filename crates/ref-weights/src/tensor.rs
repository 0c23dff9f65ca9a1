//! In-memory tensors: an element type, a shape and little-endian, C-contiguous bytes.

use std::fmt;

use crate::error::Error;

/// Element type of a [`Tensor`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DType {
    /// IEEE 754 half precision.
    F16,
    /// bfloat16 (the upper half of an `f32`).
    BF16,
    /// `f32`.
    F32,
    /// `f64`.
    F64,
    /// `i64` (torch `long`: indices, `num_batches_tracked`).
    I64,
    /// `i32`.
    I32,
    /// `i16`.
    I16,
    /// `i8`.
    I8,
    /// `u8`.
    U8,
    /// One byte, 0 or 1.
    Bool,
}

impl DType {
    /// Bytes per element.
    pub fn size_bytes(self) -> usize {
        match self {
            DType::F64 | DType::I64 => 8,
            DType::F32 | DType::I32 => 4,
            DType::F16 | DType::BF16 | DType::I16 => 2,
            DType::I8 | DType::U8 | DType::Bool => 1,
        }
    }

    /// Whether this is a floating-point type.
    pub fn is_float(self) -> bool {
        matches!(self, DType::F16 | DType::BF16 | DType::F32 | DType::F64)
    }

    /// The numpy / torch name: `float32`, `int64`, `bfloat16`, `bool`, ...
    pub fn name(self) -> &'static str {
        match self {
            DType::F16 => "float16",
            DType::BF16 => "bfloat16",
            DType::F32 => "float32",
            DType::F64 => "float64",
            DType::I64 => "int64",
            DType::I32 => "int32",
            DType::I16 => "int16",
            DType::I8 => "int8",
            DType::U8 => "uint8",
            DType::Bool => "bool",
        }
    }

    /// The inverse of [`DType::name`].
    pub fn from_name(name: &str) -> Option<DType> {
        [
            DType::F16,
            DType::BF16,
            DType::F32,
            DType::F64,
            DType::I64,
            DType::I32,
            DType::I16,
            DType::I8,
            DType::U8,
            DType::Bool,
        ]
        .into_iter()
        .find(|d| d.name() == name)
    }
}

impl fmt::Display for DType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A dense tensor: `shape` in C (row-major) order, data as little-endian bytes.
///
/// A 0-d tensor has an empty `shape` and one element.
#[derive(Clone, PartialEq)]
pub struct Tensor {
    /// Element type.
    pub dtype: DType,
    /// Extent of each dimension, outermost first.
    pub shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl fmt::Debug for Tensor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Tensor")
            .field("dtype", &self.dtype)
            .field("shape", &self.shape)
            .field("bytes", &self.bytes.len())
            .finish()
    }
}

impl Tensor {
    /// A tensor from raw little-endian, C-contiguous bytes; fails when the length does not match.
    pub fn new(dtype: DType, shape: Vec<usize>, bytes: Vec<u8>) -> Result<Tensor, Error> {
        let t = Tensor { dtype, shape, bytes };
        t.check_size()?;
        Ok(t)
    }

    /// An `f32` tensor.
    pub fn from_f32(shape: Vec<usize>, values: &[f32]) -> Result<Tensor, Error> {
        Tensor::new(DType::F32, shape, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    /// An `i64` tensor.
    pub fn from_i64(shape: Vec<usize>, values: &[i64]) -> Result<Tensor, Error> {
        Tensor::new(DType::I64, shape, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    /// Number of elements (1 for a 0-d tensor).
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }

    /// The raw little-endian, C-contiguous bytes.
    pub fn data_bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// The raw bytes, consuming the tensor.
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }

    fn check_size(&self) -> Result<(), Error> {
        let expected = self.shape.iter().try_fold(self.dtype.size_bytes(), |acc, &d| acc.checked_mul(d));
        match expected {
            Some(expected) if expected == self.bytes.len() => Ok(()),
            _ => Err(Error::TensorSize {
                dtype: self.dtype,
                shape: self.shape.clone(),
                expected: expected.unwrap_or(usize::MAX),
                actual: self.bytes.len(),
            }),
        }
    }

    /// The values as `f32`, from any dtype (`f64` and large integers are rounded, `bool` is 0 or 1).
    ///
    /// Fails only when `shape` was changed so that it no longer matches the data.
    pub fn to_f32(&self) -> Result<Vec<f32>, Error> {
        self.check_size()?;
        let b = &self.bytes;
        Ok(match self.dtype {
            DType::F32 => b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
            DType::F64 => b.chunks_exact(8).map(|c| f64::from_le_bytes(arr8(c)) as f32).collect(),
            DType::F16 => b.chunks_exact(2).map(|c| f16_to_f32(u16::from_le_bytes([c[0], c[1]]))).collect(),
            DType::BF16 => b.chunks_exact(2).map(|c| bf16_to_f32(u16::from_le_bytes([c[0], c[1]]))).collect(),
            DType::I64 => b.chunks_exact(8).map(|c| i64::from_le_bytes(arr8(c)) as f32).collect(),
            DType::I32 => b.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32).collect(),
            DType::I16 => b.chunks_exact(2).map(|c| f32::from(i16::from_le_bytes([c[0], c[1]]))).collect(),
            DType::I8 => b.iter().map(|&v| f32::from(v as i8)).collect(),
            DType::U8 => b.iter().map(|&v| f32::from(v)).collect(),
            DType::Bool => b.iter().map(|&v| if v != 0 { 1.0 } else { 0.0 }).collect(),
        })
    }

    /// The values as `i64`, from an integer or `bool` dtype. Float tensors give [`Error::Convert`].
    pub fn to_i64(&self) -> Result<Vec<i64>, Error> {
        self.check_size()?;
        let b = &self.bytes;
        Ok(match self.dtype {
            DType::I64 => b.chunks_exact(8).map(|c| i64::from_le_bytes(arr8(c))).collect(),
            DType::I32 => b.chunks_exact(4).map(|c| i64::from(i32::from_le_bytes([c[0], c[1], c[2], c[3]]))).collect(),
            DType::I16 => b.chunks_exact(2).map(|c| i64::from(i16::from_le_bytes([c[0], c[1]]))).collect(),
            DType::I8 => b.iter().map(|&v| i64::from(v as i8)).collect(),
            DType::U8 => b.iter().map(|&v| i64::from(v)).collect(),
            DType::Bool => b.iter().map(|&v| i64::from(v != 0)).collect(),
            DType::F16 | DType::BF16 | DType::F32 | DType::F64 => {
                return Err(Error::Convert { from: self.dtype, to: DType::I64 });
            }
        })
    }
}

fn arr8(c: &[u8]) -> [u8; 8] {
    [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]
}

/// IEEE half to single precision, exact (every f16 value is representable as f32).
pub(crate) fn f16_to_f32(h: u16) -> f32 {
    let sign = u32::from(h >> 15) << 31;
    let exp = u32::from((h >> 10) & 0x1f);
    let mant = u32::from(h & 0x3ff);
    let bits = match exp {
        0 if mant == 0 => sign,
        0 => {
            // Subnormal: shift the mantissa up until its leading one is the implicit bit.
            let (mut e, mut m) = (127 - 15 + 1, mant);
            while m & 0x400 == 0 {
                m <<= 1;
                e -= 1;
            }
            sign | (e << 23) | ((m & 0x3ff) << 13)
        }
        0x1f => sign | 0x7f80_0000 | (mant << 13),
        _ => sign | ((exp + 127 - 15) << 23) | (mant << 13),
    };
    f32::from_bits(bits)
}

/// bfloat16 to single precision: bfloat16 is the upper 16 bits of an f32.
pub(crate) fn bf16_to_f32(h: u16) -> f32 {
    f32::from_bits(u32::from(h) << 16)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An independent reference: sign * mantissa * 2^exponent, computed in f64.
    fn f16_reference(h: u16) -> f64 {
        let sign = if h >> 15 == 1 { -1.0 } else { 1.0 };
        let exp = i32::from((h >> 10) & 0x1f);
        let mant = f64::from(h & 0x3ff);
        match exp {
            0 => sign * mant * 2f64.powi(-24),
            0x1f if mant == 0.0 => sign * f64::INFINITY,
            0x1f => f64::NAN,
            _ => sign * (1024.0 + mant) * 2f64.powi(exp - 25),
        }
    }

    #[test]
    fn f16_all_65536_values_match_the_reference() {
        for h in 0..=u16::MAX {
            let got = f64::from(f16_to_f32(h));
            let want = f16_reference(h);
            if want.is_nan() {
                assert!(got.is_nan(), "{h:#06x}");
            } else {
                assert_eq!(got.to_bits(), want.to_bits(), "{h:#06x}: {got} vs {want}");
            }
        }
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x7bff), 65504.0);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24));
        assert!(f16_to_f32(0x8000).is_sign_negative());
    }

    #[test]
    fn bf16_is_the_upper_half_of_f32() {
        for v in [1.0f32, -3.5, 1e-30, 3e38, f32::INFINITY] {
            let h = (v.to_bits() >> 16) as u16;
            assert_eq!(bf16_to_f32(h).to_bits(), v.to_bits() & 0xffff_0000);
        }
    }

    #[test]
    fn conversions_from_every_dtype() -> Result<(), Error> {
        let cases: Vec<(DType, Vec<u8>, Vec<f32>)> = vec![
            (DType::F64, [1.5f64, -2.0].iter().flat_map(|v| v.to_le_bytes()).collect(), vec![1.5, -2.0]),
            (DType::F16, vec![0x00, 0x3c, 0x00, 0xc0], vec![1.0, -2.0]),
            (DType::BF16, vec![0x80, 0x3f, 0x40, 0xc0], vec![1.0, -3.0]),
            (DType::I64, [7i64, -9].iter().flat_map(|v| v.to_le_bytes()).collect(), vec![7.0, -9.0]),
            (DType::I32, [7i32, -9].iter().flat_map(|v| v.to_le_bytes()).collect(), vec![7.0, -9.0]),
            (DType::I16, [7i16, -9].iter().flat_map(|v| v.to_le_bytes()).collect(), vec![7.0, -9.0]),
            (DType::I8, vec![7, 0xf7], vec![7.0, -9.0]),
            (DType::U8, vec![7, 0xf7], vec![7.0, 247.0]),
            (DType::Bool, vec![1, 0], vec![1.0, 0.0]),
        ];
        for (dtype, bytes, want) in cases {
            let t = Tensor::new(dtype, vec![2], bytes)?;
            assert_eq!(t.to_f32()?, want, "{dtype}");
            if !dtype.is_float() {
                let ints: Vec<i64> = want.iter().map(|&v| v as i64).collect();
                assert_eq!(t.to_i64()?, ints, "{dtype}");
            }
        }
        Ok(())
    }

    #[test]
    fn float_to_i64_is_refused_and_sizes_are_checked() -> Result<(), Error> {
        let t = Tensor::from_f32(vec![2], &[1.0, 2.0])?;
        assert!(matches!(t.to_i64(), Err(Error::Convert { from: DType::F32, to: DType::I64 })));
        assert!(matches!(Tensor::new(DType::F32, vec![3], vec![0; 8]), Err(Error::TensorSize { expected: 12, .. })));
        let mut bad = t.clone();
        bad.shape = vec![3];
        assert!(bad.to_f32().is_err());
        let scalar = Tensor::from_i64(vec![], &[1000])?;
        assert_eq!((scalar.numel(), scalar.to_i64()?), (1, vec![1000]));
        assert_eq!(DType::from_name("bfloat16"), Some(DType::BF16));
        Ok(())
    }
}
