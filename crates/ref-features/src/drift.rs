//! How far one feature set is from another of the same image: the measure of a reduced-precision
//! path (`--precision bf16`) against fp32, or of any change to an extractor.
//!
//! Each keypoint of `b` is paired with the nearest keypoint of `a` (a grid of 1 px cells, so
//! only neighbours within a cell are searched). It is at the same position (within 1e-3 px),
//! moved (within 1 px) or new; the descriptors and scores of same-position pairs are compared
//! (among several `a` keypoints at one position, with the most similar descriptor).

use std::collections::HashMap;

use crate::Features;

/// Positions closer than this (pixels) count as the same keypoint.
pub const SAME_POSITION_PX: f32 = 1e-3;

/// Feature drift of `b` against `a`, summed over images ([`FeatureDrift::add`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FeatureDrift {
    /// Image pairs compared.
    pub images: usize,
    /// Keypoints of `a` and of `b`, over all images.
    pub keypoints_a: usize,
    pub keypoints_b: usize,
    /// `b` keypoints at an `a` keypoint's position (within [`SAME_POSITION_PX`]).
    pub same_position: usize,
    /// `b` keypoints within 1 px of an `a` keypoint, but not at it.
    pub within_1px: usize,
    /// `b` keypoints farther than 1 px from every `a` keypoint.
    pub new: usize,
    /// Smallest and mean descriptor cosine of same-position keypoints (1 when there are none).
    pub cosine_min: f64,
    pub cosine_mean: f64,
    /// Largest score difference of same-position keypoints, relative to `a`'s score.
    pub score_rel_max: f64,
    /// Images whose descriptor dimensions differ (their keypoints are counted, their
    /// descriptors not compared).
    pub dim_mismatch: usize,
    #[serde(skip)]
    cosine_sum: f64,
    #[serde(skip)]
    compared: usize,
}

impl Default for FeatureDrift {
    fn default() -> Self {
        FeatureDrift {
            images: 0,
            keypoints_a: 0,
            keypoints_b: 0,
            same_position: 0,
            within_1px: 0,
            new: 0,
            cosine_min: 1.0,
            cosine_mean: 1.0,
            score_rel_max: 0.0,
            dim_mismatch: 0,
            cosine_sum: 0.0,
            compared: 0,
        }
    }
}

impl FeatureDrift {
    /// The drift of `b` against `a` for a list of image pairs.
    pub fn of<'a>(pairs: impl IntoIterator<Item = (&'a Features, &'a Features)>) -> Self {
        let mut d = FeatureDrift::default();
        for (a, b) in pairs {
            d.add(a, b);
        }
        d
    }

    /// Adds one image's pair of feature sets.
    pub fn add(&mut self, a: &Features, b: &Features) {
        self.images += 1;
        self.keypoints_a += a.len();
        self.keypoints_b += b.len();
        let compare_descriptors = a.dim == b.dim;
        if !compare_descriptors {
            self.dim_mismatch += 1;
        }
        let cell = |x: f32| x.floor() as i64;
        let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (i, k) in a.keypoints.iter().enumerate() {
            grid.entry((cell(k.x), cell(k.y))).or_default().push(i);
        }
        let cosine = |i: usize, j: usize| -> f64 {
            a.descriptor(i).iter().zip(b.descriptor(j)).map(|(x, y)| f64::from(*x) * f64::from(*y)).sum()
        };
        for (j, k) in b.keypoints.iter().enumerate() {
            let (cx, cy) = (cell(k.x), cell(k.y));
            // The nearest `a` keypoint; among several at the same position (SIFT puts one per
            // orientation at a point), the one with the most similar descriptor. Ties to the
            // lower index, so the pairing does not depend on the map.
            let mut best: Option<(f32, usize)> = None;
            let mut same: Option<(f64, usize)> = None;
            for gx in cx - 1..=cx + 1 {
                for gy in cy - 1..=cy + 1 {
                    for &i in grid.get(&(gx, gy)).map_or(&[][..], Vec::as_slice) {
                        let o = &a.keypoints[i];
                        let dist = (o.x - k.x).hypot(o.y - k.y);
                        if best.is_none_or(|(bd, bi)| dist < bd || (dist == bd && i < bi)) {
                            best = Some((dist, i));
                        }
                        if dist <= SAME_POSITION_PX {
                            let c = if compare_descriptors { cosine(i, j) } else { 0.0 };
                            if same.is_none_or(|(sc, si)| c > sc || (c == sc && i < si)) {
                                same = Some((c, i));
                            }
                        }
                    }
                }
            }
            if let Some((c, i)) = same {
                self.same_position += 1;
                if compare_descriptors {
                    self.cosine_min = self.cosine_min.min(c);
                    self.cosine_sum += c;
                    self.compared += 1;
                }
                let (s0, s1) = (f64::from(a.scores[i]), f64::from(b.scores[j]));
                self.score_rel_max = self.score_rel_max.max((s1 - s0).abs() / s0.abs().max(1e-12));
            } else if best.is_some_and(|(dist, _)| dist <= 1.0) {
                self.within_1px += 1;
            } else {
                self.new += 1;
            }
        }
        self.cosine_mean = if self.compared == 0 { 1.0 } else { self.cosine_sum / self.compared as f64 };
    }

    /// Adds another drift (of other images) to this one.
    pub fn merge(&mut self, o: &FeatureDrift) {
        self.images += o.images;
        self.keypoints_a += o.keypoints_a;
        self.keypoints_b += o.keypoints_b;
        self.same_position += o.same_position;
        self.within_1px += o.within_1px;
        self.new += o.new;
        self.cosine_min = self.cosine_min.min(o.cosine_min);
        self.score_rel_max = self.score_rel_max.max(o.score_rel_max);
        self.dim_mismatch += o.dim_mismatch;
        self.cosine_sum += o.cosine_sum;
        self.compared += o.compared;
        self.cosine_mean = if self.compared == 0 { 1.0 } else { self.cosine_sum / self.compared as f64 };
    }

    /// The fraction of `b`'s keypoints at an `a` keypoint's position (1 when `b` has none).
    pub fn same_position_fraction(&self) -> f64 {
        if self.keypoints_b == 0 { 1.0 } else { self.same_position as f64 / self.keypoints_b as f64 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Keypoint;

    fn features(points: &[(f32, f32)], descriptors: &[[f32; 2]]) -> Features {
        let mut f = Features::empty([64, 64], 2);
        for (&(x, y), d) in points.iter().zip(descriptors) {
            f.keypoints.push(Keypoint { x, y, scale: 1.0 });
            f.scores.push(1.0);
            f.descriptors.extend_from_slice(d);
        }
        f
    }

    #[test]
    fn identical_sets_do_not_drift() {
        let a = features(&[(1.0, 2.0), (10.5, 3.25), (40.0, 40.0)], &[[1.0, 0.0], [0.0, 1.0], [0.6, 0.8]]);
        let d = FeatureDrift::of([(&a, &a)]);
        assert_eq!((d.images, d.keypoints_a, d.keypoints_b, d.same_position, d.within_1px, d.new), (1, 3, 3, 3, 0, 0));
        assert!((d.cosine_min - 1.0).abs() < 1e-6 && (d.cosine_mean - 1.0).abs() < 1e-6, "{d:?}");
        assert_eq!(d.score_rel_max, 0.0);
        assert_eq!(d.same_position_fraction(), 1.0);
    }

    #[test]
    fn moved_new_and_turned_keypoints_are_told_apart() {
        let a = features(&[(1.0, 2.0), (10.5, 3.25), (40.0, 40.0)], &[[1.0, 0.0], [0.0, 1.0], [0.6, 0.8]]);
        // The first stays with a turned descriptor (cosine 0.6), the second moves 0.5 px, the
        // third 2 px (new); a fourth is across a cell border from the second, 0.9 px away.
        let mut b = features(
            &[(1.0, 2.0), (11.0, 3.25), (42.0, 40.0), (10.5, 4.15)],
            &[[0.6, 0.8], [0.0, 1.0], [0.6, 0.8], [1.0, 0.0]],
        );
        b.scores[0] = 1.5;
        let d = FeatureDrift::of([(&a, &b)]);
        assert_eq!((d.same_position, d.within_1px, d.new), (1, 2, 1), "{d:?}");
        assert!((d.cosine_min - 0.6).abs() < 1e-6 && (d.cosine_mean - 0.6).abs() < 1e-6, "{d:?}");
        assert!((d.score_rel_max - 0.5).abs() < 1e-12, "{d:?}");
        assert!((d.same_position_fraction() - 0.25).abs() < 1e-12);
        // Summed over images: the mean is over every compared keypoint.
        let d2 = FeatureDrift::of([(&a, &b), (&a, &a)]);
        assert_eq!((d2.images, d2.same_position, d2.keypoints_b), (2, 4, 7));
        assert!((d2.cosine_mean - (0.6 + 3.0) / 4.0).abs() < 1e-6, "{d2:?}");
        let mut merged = FeatureDrift::of([(&a, &b)]);
        merged.merge(&FeatureDrift::of([(&a, &a)]));
        assert_eq!(merged, d2);
    }

    #[test]
    fn keypoints_sharing_a_position_pair_with_their_own_descriptor() {
        // SIFT's way: two orientations at one point, two descriptors.
        let a = features(&[(5.0, 5.0), (5.0, 5.0)], &[[1.0, 0.0], [0.0, 1.0]]);
        let d = FeatureDrift::of([(&a, &a)]);
        assert_eq!(d.same_position, 2);
        assert!((d.cosine_min - 1.0).abs() < 1e-12, "{d:?}");
    }

    #[test]
    fn another_dimension_is_counted_not_compared() {
        let a = features(&[(1.0, 2.0)], &[[1.0, 0.0]]);
        let mut b = Features::empty([64, 64], 1);
        b.keypoints.push(Keypoint { x: 1.0, y: 2.0, scale: 1.0 });
        b.scores.push(1.0);
        b.descriptors.push(1.0);
        let d = FeatureDrift::of([(&a, &b)]);
        assert_eq!((d.dim_mismatch, d.same_position), (1, 1));
        assert_eq!(d.cosine_mean, 1.0);
    }
}
