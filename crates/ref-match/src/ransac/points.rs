//! The correspondences as a structure of arrays, laid out once per RANSAC run, so that the
//! estimators' inlier counts (every correspondence, every hypothesis: the hot loop of a
//! wrong image pair, where all 10000 iterations run) read four contiguous `f64` columns that
//! the compiler vectorises.

use super::Correspondence;

/// Columns of `[a.x, a.y, b.x, b.y]`, all of the same length, and the ranges of the values
/// (for the homography's division-free test).
#[derive(Debug, Clone)]
pub(crate) struct Points {
    ax: Vec<f64>,
    ay: Vec<f64>,
    bx: Vec<f64>,
    by: Vec<f64>,
    b_norm_sq_max: f64,
    a_abs_max: [f64; 2],
}

impl Points {
    pub fn new(data: &[Correspondence]) -> Self {
        let max = |f: fn(&Correspondence) -> f64| data.iter().map(f).fold(0.0, f64::max);
        Points {
            ax: data.iter().map(|c| c.a[0]).collect(),
            ay: data.iter().map(|c| c.a[1]).collect(),
            bx: data.iter().map(|c| c.b[0]).collect(),
            by: data.iter().map(|c| c.b[1]).collect(),
            b_norm_sq_max: max(|c| c.b[0] * c.b[0] + c.b[1] * c.b[1]),
            a_abs_max: [max(|c| c.a[0].abs()), max(|c| c.a[1].abs())],
        }
    }

    /// `max |b|²` over the points (0 for none).
    pub fn b_norm_sq_max(&self) -> f64 {
        self.b_norm_sq_max
    }

    /// `[max |a.x|, max |a.y|]` over the points.
    pub fn a_abs_max(&self) -> [f64; 2] {
        self.a_abs_max
    }

    pub fn len(&self) -> usize {
        self.ax.len()
    }

    /// Correspondence `i`, as it was given.
    pub fn get(&self, i: usize) -> Correspondence {
        Correspondence { a: [self.ax[i], self.ay[i]], b: [self.bx[i], self.by[i]] }
    }

    /// The four columns cut to one length, so that indexing them in a loop over `0..len`
    /// needs no bounds checks (which would stop vectorisation).
    pub fn columns(&self) -> [&[f64]; 4] {
        let n = self.len();
        [&self.ax[..n], &self.ay[..n], &self.bx[..n], &self.by[..n]]
    }
}
