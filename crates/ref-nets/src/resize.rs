//! Bilinear resizing exactly as PyTorch's `F.interpolate(mode='bilinear')` computes it on the
//! CPU (float32, `align_corners` False or True), which R2D2's pyramid and D2-Net's multi-scale
//! extraction use.

use crate::dense::Dense;

/// Source index and weights of one output coordinate (PyTorch `area_pixel_compute_source_index`).
fn taps(out: usize, input: usize, align_corners: bool) -> Vec<(usize, usize, f32, f32)> {
    let scale: f32 = if align_corners {
        if out > 1 { (input as f32 - 1.0) / (out as f32 - 1.0) } else { 0.0 }
    } else {
        input as f32 / out as f32
    };
    (0..out)
        .map(|d| {
            let src = if align_corners { scale * d as f32 } else { (scale * (d as f32 + 0.5) - 0.5).max(0.0) };
            let i0 = (src as usize).min(input - 1);
            let step = usize::from(i0 < input - 1);
            let l1 = src - i0 as f32;
            (i0, i0 + step, 1.0 - l1, l1)
        })
        .collect()
}

/// Resizes every channel of `src` to `out_h x out_w`.
pub fn bilinear(src: &Dense, out_h: usize, out_w: usize, align_corners: bool) -> Dense {
    let ty = taps(out_h, src.h, align_corners);
    let tx = taps(out_w, src.w, align_corners);
    let mut data = Vec::with_capacity(src.c * out_h * out_w);
    for c in 0..src.c {
        let plane = src.channel(c);
        for &(y0, y1, hy0, hy1) in &ty {
            let (r0, r1) = (&plane[y0 * src.w..(y0 + 1) * src.w], &plane[y1 * src.w..(y1 + 1) * src.w]);
            for &(x0, x1, wx0, wx1) in &tx {
                data.push(hy0 * (wx0 * r0[x0] + wx1 * r0[x1]) + hy1 * (wx0 * r1[x0] + wx1 * r1[x1]));
            }
        }
    }
    Dense { c: src.c, h: out_h, w: out_w, data }
}

/// Python's `round` (half to even), as R2D2 uses it for pyramid sizes.
pub fn py_round(v: f64) -> usize {
    let r = v.round();
    let r = if (v - v.trunc()).abs() == 0.5 && r % 2.0 != 0.0 { r - v.signum() } else { r };
    r.max(0.0) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_pixel_downscale_and_corners() {
        let d = Dense { c: 1, h: 1, w: 4, data: vec![0.0, 1.0, 2.0, 3.0] };
        // align_corners=False, 4 -> 2: sources 0.5 and 2.5.
        assert_eq!(bilinear(&d, 1, 2, false).data, vec![0.5, 2.5]);
        // align_corners=True, 4 -> 3: sources 0, 1.5, 3.
        assert_eq!(bilinear(&d, 1, 3, true).data, vec![0.0, 1.5, 3.0]);
        // Upscaling clamps the first source at 0: 2 -> 4 gives -0.25 -> 0.
        let u = bilinear(&Dense { c: 1, h: 1, w: 2, data: vec![0.0, 1.0] }, 1, 4, false);
        assert_eq!(u.data, vec![0.0, 0.25, 0.75, 1.0]);
        assert_eq!((py_round(2.5), py_round(3.5), py_round(160.6)), (2, 4, 161));
    }
}
