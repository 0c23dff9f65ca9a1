//! The similarity tile `dst = a · bᵀ`: one call of the `gemm` crate, whose only API is an
//! `unsafe fn` over raw pointers and strides. It is tested against [`tile_reference`], a plain
//! safe loop. (The crate's other unsafe code is the AVX-512 inlier count in `ransac::simd`.)
#![allow(unsafe_code)]

/// Writes `dst[r * cols + c] = a[r] · b[c]` for `rows` descriptors `a` and `cols` descriptors `b`
/// of length `dim` (both row-major, contiguous). `bᵀ` is read through a strided view (row
/// stride 1, column stride `dim`), so nothing is transposed or copied. Single-threaded: callers
/// parallelise over tiles, which keeps the result independent of the thread count.
///
/// # Panics
/// When a slice is shorter than its shape says (a bug in the caller, never user input).
pub(crate) fn tile(a: &[f32], rows: usize, b: &[f32], cols: usize, dim: usize, dst: &mut [f32]) {
    assert!(a.len() >= rows * dim && b.len() >= cols * dim && dst.len() >= rows * cols, "tile shapes");
    if rows == 0 || cols == 0 {
        return;
    }
    if dim == 0 {
        dst[..rows * cols].fill(0.0);
        return;
    }
    let (Ok(cols_i), Ok(dim_i)) = (isize::try_from(cols), isize::try_from(dim)) else {
        panic!("tile dimensions overflow isize");
    };
    // SAFETY: the assert above guarantees that every element gemm addresses is in bounds:
    // dst element (r, c) at r * cols + c < rows * cols <= dst.len(); lhs element (r, k) at
    // r * dim + k < rows * dim <= a.len(); rhs element (k, c) (that is b[c][k]) at c * dim + k <
    // cols * dim <= b.len(). `dst` is borrowed mutably and does not alias `a` or `b` (shared
    // borrows). With `read_dst = false` gemm never reads dst, so its previous contents (any
    // initialised f32) do not matter; T = f32 is one of the types gemm supports (no panic).
    unsafe {
        gemm::gemm(
            rows,
            cols,
            dim,
            dst.as_mut_ptr(),
            1,
            cols_i,
            false,
            a.as_ptr(),
            1,
            dim_i,
            b.as_ptr(),
            dim_i,
            1,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The safe reference [`tile`] is tested against: the same products, summed in index order.
#[cfg(test)]
pub(crate) fn tile_reference(a: &[f32], rows: usize, b: &[f32], cols: usize, dim: usize, dst: &mut [f32]) {
    for r in 0..rows {
        for c in 0..cols {
            let (x, y) = (&a[r * dim..(r + 1) * dim], &b[c * dim..(c + 1) * dim]);
            dst[r * cols + c] = x.iter().zip(y).map(|(p, q)| p * q).sum();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random(rng: &mut rand_pcg::Pcg64, n: usize, integer: bool) -> Vec<f32> {
        (0..n)
            .map(|_| if integer { rng.random_range(-8i32..=8) as f32 } else { rng.random_range(-1.0f32..1.0) })
            .collect()
    }

    #[test]
    fn gemm_tile_equals_reference() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        for &(rows, cols, dim) in &[(1, 1, 1), (3, 5, 2), (17, 33, 5), (64, 100, 128), (129, 7, 31), (2, 300, 64)] {
            for integer in [false, true] {
                let a = random(&mut rng, rows * dim, integer);
                let b = random(&mut rng, cols * dim, integer);
                let mut got = vec![f32::NAN; rows * cols];
                let mut want = vec![0.0; rows * cols];
                tile(&a, rows, &b, cols, dim, &mut got);
                tile_reference(&a, rows, &b, cols, dim, &mut want);
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    if integer {
                        // Small integers: every partial sum is exact in f32, whatever the order.
                        assert_eq!(g, w, "{rows}x{cols}x{dim} element {i}");
                    } else {
                        // Summation order differs (gemm's blocking and FMA); |a·b| <= dim.
                        assert!((g - w).abs() <= 1e-6 * dim as f32, "{rows}x{cols}x{dim} element {i}: {g} vs {w}");
                    }
                }
            }
        }
    }

    #[test]
    fn empty_and_zero_dimension() {
        let mut dst = vec![5.0; 6];
        tile(&[], 2, &[], 3, 0, &mut dst);
        assert_eq!(dst, vec![0.0; 6]);
        tile(&[], 0, &[1.0], 1, 1, &mut dst);
    }
}
