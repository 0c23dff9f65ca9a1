//! Dense maps on the CPU side: `C x H x W` float32, row-major, one image.

/// A dense `C x H x W` map.
#[derive(Clone, PartialEq)]
pub struct Dense {
    pub c: usize,
    pub h: usize,
    pub w: usize,
    pub data: Vec<f32>,
}

impl std::fmt::Debug for Dense {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Dense({}x{}x{})", self.c, self.h, self.w)
    }
}

impl Dense {
    pub fn zeros(c: usize, h: usize, w: usize) -> Self {
        Dense { c, h, w, data: vec![0.0; c * h * w] }
    }

    /// Value at channel `c`, row `y`, column `x`.
    #[inline]
    pub fn at(&self, c: usize, y: usize, x: usize) -> f32 {
        self.data[(c * self.h + y) * self.w + x]
    }

    /// One channel as a slice of `H * W` values.
    pub fn channel(&self, c: usize) -> &[f32] {
        &self.data[c * self.h * self.w..(c + 1) * self.h * self.w]
    }

    /// Every `step`-th row and column from 0 (numpy `[:, 0::step, 0::step]`).
    pub fn subsample(&self, step: usize) -> Dense {
        let (h, w) = (self.h.div_ceil(step), self.w.div_ceil(step));
        let mut data = Vec::with_capacity(self.c * h * w);
        for c in 0..self.c {
            for y in (0..self.h).step_by(step) {
                for x in (0..self.w).step_by(step) {
                    data.push(self.at(c, y, x));
                }
            }
        }
        Dense { c: self.c, h, w, data }
    }

    /// Rotated by 90 degrees counter-clockwise in the image plane (`torch.rot90(k=1, dims=(1, 2))`
    /// on a CHW map): output (y, x) = input (x, W - 1 - y).
    pub fn rot90_ccw(&self) -> Dense {
        let (h, w) = (self.w, self.h);
        let mut data = Vec::with_capacity(self.data.len());
        for c in 0..self.c {
            for y in 0..h {
                for x in 0..w {
                    data.push(self.at(c, x, self.w - 1 - y));
                }
            }
        }
        Dense { c: self.c, h, w, data }
    }

    /// Largest absolute difference to another map of the same shape (`None` if shapes differ).
    pub fn max_abs_diff(&self, other: &Dense) -> Option<f32> {
        ((self.c, self.h, self.w) == (other.c, other.h, other.w))
            .then(|| self.data.iter().zip(&other.data).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rot90_four_times_is_identity_and_subsample_picks_grid() {
        let d = Dense { c: 2, h: 2, w: 3, data: (0..12).map(|v| v as f32).collect() };
        let r = d.rot90_ccw();
        assert_eq!((r.h, r.w), (3, 2));
        // numpy rot90 of [[0,1,2],[3,4,5]] is [[2,5],[1,4],[0,3]].
        assert_eq!(&r.data[..6], &[2.0, 5.0, 1.0, 4.0, 0.0, 3.0]);
        assert_eq!(r.rot90_ccw().rot90_ccw().rot90_ccw(), d);
        assert_eq!(d.subsample(2).data, vec![0.0, 2.0, 6.0, 8.0]);
    }
}
