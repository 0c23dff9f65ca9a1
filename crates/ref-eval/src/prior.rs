//! The paper's rotation-prior matching (ReF's ablation): with unpooled descriptors of a
//! group-equivariant network, a known rotation between two images is a cyclic shift of each
//! field's orientation channels, so the query's channels are shifted by the relative rotation
//! (rounded to the group's step) before mutual nearest neighbours.
//!
//! Layout: a descriptor of dimension `group * fields` holds field `f`'s orientation `r` at
//! `group * f + r` (orientation `r` = a rotation by `r * 360 / group` degrees), as ReF's
//! unpooled maps do (`ref_nets::refnet`). Direction: a reference camera yawed by `a` degrees
//! sees the query's content turned clockwise by `a` (docs/conventions.md), and for such a
//! turn by `s` steps the reference's channel `r` holds what the query's channel `r + s`
//! holds; so the shifted query has `q'[group f + r] = q[group f + (r + s) mod group]` with
//! `s = round(a / step)`. `ref-methods`' tests check this on the shipped ReF at 90 degrees,
//! with the opposite shift as the negative control.

use ref_features::Features;

use crate::EvalError;

/// Rotation-prior matching for descriptors of a cyclic group of order `group`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RotationPrior {
    pub group: usize,
}

impl RotationPrior {
    /// The shift (in group steps, `0..group`) for a reference camera yawed by `yaw_deg`
    /// relative to the query: the yaw rounded to the nearest step (halves away from zero).
    pub fn shift_for(&self, yaw_deg: f64) -> usize {
        let step = 360.0 / self.group as f64;
        let s = (yaw_deg / step).round() as i64;
        s.rem_euclid(self.group as i64) as usize
    }

    /// `f` with each field's orientation channels shifted by `shift` steps (see the module
    /// documentation); the descriptors stay unit length (a permutation).
    ///
    /// # Errors
    /// When the descriptor dimension is not a multiple of the group order.
    pub fn shifted(&self, f: &Features, shift: usize) -> Result<Features, EvalError> {
        let g = self.group;
        if g == 0 || !f.dim.is_multiple_of(g) {
            return Err(EvalError::Config(format!(
                "the rotation prior needs descriptors of {g} orientation channels per field; these have {} dimensions \
                 (use unpooled descriptors)",
                f.dim
            )));
        }
        let s = shift % g;
        let mut out = f.clone();
        if s == 0 {
            return Ok(out);
        }
        for (dst, src) in out.descriptors.chunks_exact_mut(f.dim).zip(f.descriptors.chunks_exact(f.dim)) {
            for (df, sf) in dst.chunks_exact_mut(g).zip(src.chunks_exact(g)) {
                for (r, d) in df.iter_mut().enumerate() {
                    *d = sf[(r + s) % g];
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shifts_round_the_yaw_and_permute_within_each_field() {
        let p = RotationPrior { group: 8 };
        let shifts: Vec<usize> = [0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0, 180.0, -45.0, 360.0, 22.5]
            .iter()
            .map(|&a| p.shift_for(a))
            .collect();
        assert_eq!(shifts, [0, 0, 1, 1, 1, 2, 2, 4, 7, 0, 1]);
        let mut f = Features::empty([4, 4], 16);
        f.descriptors = (0..32).map(|v| v as f32).collect();
        let s = p.shifted(&f, 3).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(&s.descriptors[..8], &[3.0, 4.0, 5.0, 6.0, 7.0, 0.0, 1.0, 2.0]);
        assert_eq!(&s.descriptors[8..16], &[11.0, 12.0, 13.0, 14.0, 15.0, 8.0, 9.0, 10.0]);
        assert_eq!(&s.descriptors[16..24], &[19.0, 20.0, 21.0, 22.0, 23.0, 16.0, 17.0, 18.0]);
        // Shifting by s then by group - s gives the descriptors back; 0 is the identity.
        let back = p.shifted(&s, 5).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.descriptors, f.descriptors);
        assert_eq!(p.shifted(&f, 0).unwrap_or_else(|e| panic!("{e}")).descriptors, f.descriptors);
        let pooled = Features::empty([4, 4], 12);
        assert!(p.shifted(&pooled, 1).is_err(), "12 is not a multiple of 8");
    }
}
