//! Scalar helpers with OpenCV's semantics: `cvRound`, `hal::fastAtan2`, `hal::exp32f`,
//! `hal::magnitude32f`. The slice versions are written as straight-line arithmetic so that the
//! compiler vectorises them (the hot loops of the orientation and descriptor stages).

/// OpenCV's `cvRound` for `float`: round half to even (the SSE `cvtss2si` default mode).
#[inline]
pub(crate) fn cv_round(v: f32) -> i32 {
    v.round_ties_even() as i32
}

/// OpenCV's `cvRound` for `double`.
#[inline]
pub(crate) fn cv_round_f64(v: f64) -> i64 {
    v.round_ties_even() as i64
}

// The coefficients of OpenCV's `fastAtan2` (core/src/mathfuncs_core.simd.hpp), folded with
// 180/pi in single precision as the C++ constants are. The literals are OpenCV's, verbatim
// (parsed to the nearest f32 as the C++ `f` literals are).
const RAD_TO_DEG: f32 = (180.0 / std::f64::consts::PI) as f32;
#[allow(clippy::excessive_precision)]
const ATAN2_P1: f32 = 0.999_787_841_279_480_7_f32 * RAD_TO_DEG;
#[allow(clippy::excessive_precision)]
const ATAN2_P3: f32 = -0.325_808_397_464_097_5_f32 * RAD_TO_DEG;
#[allow(clippy::excessive_precision)]
const ATAN2_P5: f32 = 0.155_578_651_846_328_1_f32 * RAD_TO_DEG;
#[allow(clippy::excessive_precision)]
const ATAN2_P7: f32 = -0.044_326_555_547_921_28_f32 * RAD_TO_DEG;

/// OpenCV's `fastAtan2(y, x)` in degrees, in [0, 360): a 7th-order polynomial (about 0.01 degree
/// error), evaluated with fused multiply-adds as OpenCV's SIMD path (`v_atan_f32`) does.
#[inline]
pub(crate) fn fast_atan2_deg(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let c = ax.min(ay) / (ax.max(ay) + f64::EPSILON as f32);
    let cc = c * c;
    let a = ATAN2_P7.mul_add(cc, ATAN2_P5).mul_add(cc, ATAN2_P3).mul_add(cc, ATAN2_P1) * c;
    let a = if ax >= ay { a } else { 90.0 - a };
    let a = if x < 0.0 { 180.0 - a } else { a };
    if y < 0.0 { 360.0 - a } else { a }
}

/// `out[k] = fast_atan2_deg(y[k], x[k])`.
pub(crate) fn atan2_deg_slice(y: &[f32], x: &[f32], out: &mut [f32]) {
    for ((o, &yv), &xv) in out.iter_mut().zip(y).zip(x) {
        *o = fast_atan2_deg(yv, xv);
    }
}

/// `out[k] = sqrt(x[k]^2 + y[k]^2)`.
pub(crate) fn magnitude_slice(x: &[f32], y: &[f32], out: &mut [f32]) {
    for ((o, &xv), &yv) in out.iter_mut().zip(x).zip(y) {
        *o = xv.mul_add(xv, yv * yv).sqrt();
    }
}

/// `e^x` in single precision (Cephes `expf`: range reduction by ln 2 and a degree-5 polynomial;
/// within 2 ulp of the exact value on [-87, 88], and clamped outside it). OpenCV's `exp32f` is a
/// different table-based approximation of the same accuracy; both differ from the exact value
/// only in the last bits.
#[inline]
#[allow(clippy::excessive_precision)] // Cephes' coefficients, verbatim
pub(crate) fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_375;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * LOG2E + 0.5).floor();
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r + 1.666_666_5e-1)
        * r
        + 5.000_000_1e-1;
    let e = p * (r * r) + r + 1.0;
    e * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// `v[k] = e^v[k]`.
pub(crate) fn exp_slice(v: &mut [f32]) {
    for x in v.iter_mut() {
        *x = exp_f32(*x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cv_round_is_half_to_even() {
        assert_eq!([cv_round(0.5), cv_round(1.5), cv_round(2.5), cv_round(-0.5), cv_round(-1.5)], [0, 2, 2, 0, -2]);
        assert_eq!(cv_round(2.4999), 2);
        assert_eq!(cv_round_f64(10.5), 10);
        assert_eq!(cv_round_f64(11.5), 12);
    }

    #[test]
    fn fast_atan2_is_close_to_atan2_in_all_quadrants() {
        let mut worst = 0.0f64;
        for k in 0..3600 {
            let t = (k as f64 + 0.37) * std::f64::consts::TAU / 3600.0;
            for r in [1e-3f64, 1.0, 250.0] {
                let (y, x) = ((r * t.sin()) as f32, (r * t.cos()) as f32);
                let exact = (y as f64).atan2(x as f64).to_degrees().rem_euclid(360.0);
                let got = fast_atan2_deg(y, x) as f64;
                let mut d = (got - exact).abs();
                d = d.min(360.0 - d);
                worst = worst.max(d);
                assert!((0.0..360.0).contains(&got) || got == 360.0, "{got}");
            }
        }
        assert!(worst < 0.01, "fastAtan2 error {worst} degrees");
        assert_eq!(fast_atan2_deg(0.0, 0.0), 0.0);
        assert_eq!(fast_atan2_deg(0.0, 1.0), 0.0);
        assert!((fast_atan2_deg(1.0, 0.0) - 90.0).abs() < 1e-3);
        assert!((fast_atan2_deg(0.0, -1.0) - 180.0).abs() < 1e-3);
        assert!((fast_atan2_deg(-1.0, 0.0) - 270.0).abs() < 1e-3);
    }

    #[test]
    fn exp_matches_libm_within_a_few_ulp() {
        let mut worst = 0.0f64;
        for k in 0..=20000 {
            let x = -60.0 + k as f32 * 0.0037;
            let exact = (x as f64).exp();
            let rel = ((exp_f32(x) as f64 - exact) / exact).abs();
            worst = worst.max(rel);
        }
        assert!(worst < 3.0 * f32::EPSILON as f64, "relative error {worst}");
        assert_eq!(exp_f32(0.0), 1.0);
        assert!(exp_f32(-1000.0) > 0.0 && exp_f32(-1000.0) < 1e-37);
    }

    #[test]
    fn slices_agree_with_scalars() {
        let x: Vec<f32> = (0..37).map(|k| (k as f32 * 0.7).sin() * 10.0).collect();
        let y: Vec<f32> = (0..37).map(|k| (k as f32 * 1.3).cos() * 10.0).collect();
        let mut a = vec![0.0; 37];
        atan2_deg_slice(&y, &x, &mut a);
        let mut m = vec![0.0; 37];
        magnitude_slice(&x, &y, &mut m);
        let mut e: Vec<f32> = x.clone();
        exp_slice(&mut e);
        for k in 0..37 {
            assert_eq!(a[k], fast_atan2_deg(y[k], x[k]));
            assert!((m[k] - x[k].hypot(y[k])).abs() < 1e-5);
            assert_eq!(e[k], exp_f32(x[k]));
        }
    }
}
