//! Accessor decoding: every component type, normalized integers (`KHR_mesh_quantization`),
//! interleaved buffer views (byte stride) and sparse substitution, with every offset and
//! length checked before anything is allocated.

use crate::ImportError;
use gltf::json::{self, accessor::ComponentType, accessor::Type, validation::Checked};
use std::borrow::Cow;
use std::path::Path;

/// An accessor without a buffer view is all zeros plus sparse values; its size then comes only
/// from the declared count, so it is capped (2^27 components = 512 MiB of f32) to refuse
/// allocation bombs.
const MAX_ZERO_FILLED_COMPONENTS: u64 = 1 << 27;

/// Reads accessors of one document.
pub struct Accessors<'a> {
    pub path: &'a Path,
    pub root: &'a json::Root,
    pub buffers: &'a [Cow<'a, [u8]>],
}

fn components(t: Type) -> usize {
    match t {
        Type::Scalar => 1,
        Type::Vec2 => 2,
        Type::Vec3 => 3,
        Type::Vec4 | Type::Mat2 => 4,
        Type::Mat3 => 9,
        Type::Mat4 => 16,
    }
}

fn component_size(c: ComponentType) -> usize {
    match c {
        ComponentType::I8 | ComponentType::U8 => 1,
        ComponentType::I16 | ComponentType::U16 => 2,
        ComponentType::U32 | ComponentType::F32 => 4,
    }
}

fn type_name(t: Type) -> &'static str {
    match t {
        Type::Scalar => "SCALAR",
        Type::Vec2 => "VEC2",
        Type::Vec3 => "VEC3",
        Type::Vec4 => "VEC4",
        Type::Mat2 => "MAT2",
        Type::Mat3 => "MAT3",
        Type::Mat4 => "MAT4",
    }
}

#[inline]
fn to_f32(c: ComponentType, normalized: bool, b: &[u8]) -> f32 {
    match c {
        ComponentType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        ComponentType::U8 if normalized => f32::from(b[0]) / 255.0,
        ComponentType::U8 => f32::from(b[0]),
        ComponentType::I8 if normalized => (f32::from(b[0] as i8) / 127.0).max(-1.0),
        ComponentType::I8 => f32::from(b[0] as i8),
        ComponentType::U16 if normalized => f32::from(u16::from_le_bytes([b[0], b[1]])) / 65535.0,
        ComponentType::U16 => f32::from(u16::from_le_bytes([b[0], b[1]])),
        ComponentType::I16 if normalized => (f32::from(i16::from_le_bytes([b[0], b[1]])) / 32767.0).max(-1.0),
        ComponentType::I16 => f32::from(i16::from_le_bytes([b[0], b[1]])),
        ComponentType::U32 if normalized => {
            (f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])) / 4294967295.0) as f32
        }
        ComponentType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
    }
}

#[inline]
fn to_u32(c: ComponentType, b: &[u8]) -> u32 {
    match c {
        ComponentType::U8 => u32::from(b[0]),
        ComponentType::U16 => u32::from(u16::from_le_bytes([b[0], b[1]])),
        ComponentType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        // Excluded by the callers; signed values are never valid indices.
        ComponentType::I8 | ComponentType::I16 | ComponentType::F32 => u32::MAX,
    }
}

/// The raw bytes an accessor (or a sparse part) reads, with its stride.
struct Span<'b> {
    data: &'b [u8],
    stride: usize,
}

impl<'a> Accessors<'a> {
    fn invalid(&self, element: &str, problem: impl Into<String>) -> ImportError {
        ImportError::invalid(self.path, element, problem)
    }

    /// Bytes of `count` elements of `elem` bytes at `offset` inside buffer view `view`.
    fn span(
        &self,
        element: &str,
        view: usize,
        offset: u64,
        count: u64,
        elem: usize,
        strided: bool,
    ) -> Result<Span<'a>, ImportError> {
        let v = self.root.buffer_views.get(view).ok_or_else(|| {
            self.invalid(
                element,
                format!("bufferView {view} does not exist ({} defined)", self.root.buffer_views.len()),
            )
        })?;
        let buffer = v.buffer.value();
        let data = self.buffers.get(buffer).ok_or_else(|| {
            self.invalid(
                &format!("bufferViews[{view}]"),
                format!("buffer {buffer} does not exist ({} defined)", self.buffers.len()),
            )
        })?;
        let view_offset = v.byte_offset.map_or(0, |o| o.0);
        let view_len = v.byte_length.0;
        let view_end = view_offset.checked_add(view_len).filter(|&e| e <= data.len() as u64).ok_or_else(|| {
            self.invalid(
                &format!("bufferViews[{view}]"),
                format!(
                    "bytes {view_offset}..{view_offset}+{view_len} run past the end of buffer {buffer} ({} bytes)",
                    data.len()
                ),
            )
        })?;
        let stride = match (strided, v.byte_stride) {
            (true, Some(s)) => s.0,
            _ => elem,
        };
        if stride < elem {
            return Err(self.invalid(
                element,
                format!("byteStride {stride} of bufferView {view} is smaller than the {elem}-byte element"),
            ));
        }
        let needed = if count == 0 {
            Some(offset)
        } else {
            (count - 1)
                .checked_mul(stride as u64)
                .and_then(|b| b.checked_add(elem as u64))
                .and_then(|b| b.checked_add(offset))
        };
        match needed {
            Some(n) if n <= view_len => {
                let start = (view_offset + offset) as usize;
                Ok(Span { data: &data[start..view_end as usize], stride })
            }
            _ => Err(self.invalid(
                element,
                format!(
                    "{count} elements of {elem} bytes (stride {stride}) at offset {offset} run past the end of bufferView {view} ({view_len} bytes)"
                ),
            )),
        }
    }

    /// Refuses accessor `index` unless its components are floats: the core specification's rule
    /// for POSITION and NORMAL, which only `KHR_mesh_quantization` relaxes.
    pub fn require_float(&self, index: usize, element: &str) -> Result<(), ImportError> {
        let (_, _, c) = self.accessor(index, element)?;
        if c != ComponentType::F32 {
            return Err(self.invalid(
                &format!("accessors[{index}]"),
                format!(
                    "{element} must have float components (found {c:?}); only KHR_mesh_quantization allows integers"
                ),
            ));
        }
        Ok(())
    }

    fn accessor(&self, index: usize, element: &str) -> Result<(&'a json::Accessor, Type, ComponentType), ImportError> {
        let acc = self.root.accessors.get(index).ok_or_else(|| {
            self.invalid(element, format!("accessor {index} does not exist ({} defined)", self.root.accessors.len()))
        })?;
        let element = format!("accessors[{index}]");
        let Checked::Valid(t) = acc.type_ else { return Err(self.invalid(&element, "invalid type")) };
        let Checked::Valid(c) = acc.component_type else { return Err(self.invalid(&element, "invalid componentType")) };
        Ok((acc, t, c.0))
    }

    /// Decodes accessor `index` into a flat vector (`ncomp` values per element) with `conv`,
    /// applying sparse substitution. `element` names the referencing element for errors.
    fn decode<T: Copy + Default>(
        &self,
        index: usize,
        element: &str,
        allowed: &[Type],
        conv: impl Fn(ComponentType, bool, &[u8]) -> T,
    ) -> Result<(Vec<T>, usize), ImportError> {
        let (acc, t, c) = self.accessor(index, element)?;
        let here = format!("accessors[{index}]");
        if !allowed.contains(&t) {
            let want: Vec<_> = allowed.iter().map(|t| type_name(*t)).collect();
            return Err(
                self.invalid(&here, format!("has type {} where {element} needs {}", type_name(t), want.join(" or ")))
            );
        }
        if matches!(t, Type::Mat2 | Type::Mat3) && component_size(c) < 4 {
            return Err(self.invalid(&here, "padded small-component matrices are not supported"));
        }
        let ncomp = components(t);
        let csize = component_size(c);
        let elem = ncomp * csize;
        let count = acc.count.0;
        let normalized = acc.normalized;
        let mut out: Vec<T>;
        if let Some(view) = acc.buffer_view {
            let span = self.span(&here, view.value(), acc.byte_offset.map_or(0, |o| o.0), count, elem, true)?;
            // The span check bounds count by the bytes present, so this allocation is honest.
            out = Vec::with_capacity(count as usize * ncomp);
            for i in 0..count as usize {
                let e = &span.data[i * span.stride..i * span.stride + elem];
                for k in 0..ncomp {
                    out.push(conv(c, normalized, &e[k * csize..]));
                }
            }
        } else {
            let total = count.saturating_mul(ncomp as u64);
            if total > MAX_ZERO_FILLED_COMPONENTS {
                return Err(self.invalid(
                    &here,
                    format!("declares count {count} with no bufferView; refusing to allocate {total} components"),
                ));
            }
            if acc.sparse.is_none() {
                return Err(self.invalid(&here, "has neither a bufferView nor sparse values"));
            }
            out = vec![T::default(); total as usize];
        }
        if let Some(sparse) = &acc.sparse {
            let n = sparse.count.0;
            if n > count {
                return Err(
                    self.invalid(&format!("{here}.sparse"), format!("count {n} exceeds the accessor's count {count}"))
                );
            }
            let Checked::Valid(ic) = sparse.indices.component_type else {
                return Err(self.invalid(&format!("{here}.sparse.indices"), "invalid componentType"));
            };
            let ic = ic.0;
            let isize = component_size(ic);
            let ispan = self.span(
                &format!("{here}.sparse.indices"),
                sparse.indices.buffer_view.value(),
                sparse.indices.byte_offset.0,
                n,
                isize,
                false,
            )?;
            let vspan = self.span(
                &format!("{here}.sparse.values"),
                sparse.values.buffer_view.value(),
                sparse.values.byte_offset.0,
                n,
                elem,
                false,
            )?;
            for j in 0..n as usize {
                let target = to_u32(ic, &ispan.data[j * isize..]) as u64;
                if target >= count {
                    return Err(self.invalid(
                        &format!("{here}.sparse.indices"),
                        format!("index {target} at position {j} is out of range for count {count}"),
                    ));
                }
                let e = &vspan.data[j * elem..(j + 1) * elem];
                for k in 0..ncomp {
                    out[target as usize * ncomp + k] = conv(c, normalized, &e[k * csize..]);
                }
            }
        }
        Ok((out, ncomp))
    }

    /// Float (or normalized / converted integer) data.
    pub fn read_f32(&self, index: usize, element: &str, allowed: &[Type]) -> Result<(Vec<f32>, usize), ImportError> {
        self.decode(index, element, allowed, to_f32)
    }

    /// Unsigned integer data (indices, joints), never normalized.
    pub fn read_u32(&self, index: usize, element: &str, allowed: &[Type]) -> Result<(Vec<u32>, usize), ImportError> {
        let (_, _, c) = self.accessor(index, element)?;
        if !matches!(c, ComponentType::U8 | ComponentType::U16 | ComponentType::U32) {
            return Err(self.invalid(
                &format!("accessors[{index}]"),
                format!("{element} needs unsigned integer components, found {c:?}"),
            ));
        }
        self.decode(index, element, allowed, |c, _, b| to_u32(c, b))
    }
}
