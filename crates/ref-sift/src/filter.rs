//! Keypoint list clean-up, as OpenCV's `KeyPointsFilter` does it after detection
//! (`removeDuplicatedSorted`, then `retainBest` when a feature budget is set), and the output
//! order.

use crate::extrema::Detection;
use std::cmp::Ordering;

/// OpenCV's `KeyPoint12_LessThan`: x and y ascending, size descending, angle ascending, response
/// descending, octave descending.
fn opencv_order(a: &Detection, b: &Detection) -> Ordering {
    let (a, b) = (&a.kp, &b.kp);
    a.x.total_cmp(&b.x)
        .then(a.y.total_cmp(&b.y))
        .then(b.size.total_cmp(&a.size))
        .then(a.angle_deg.total_cmp(&b.angle_deg))
        .then(b.response.total_cmp(&a.response))
        .then(b.octave.cmp(&a.octave))
}

/// Sorts in OpenCV's order and drops keypoints equal to the previous kept one in position, size
/// and angle (`removeDuplicatedSorted`), then orders by response, strongest first (ties keep
/// the OpenCV order, so the result is a total order independent of detection order).
pub(crate) fn dedup_and_order(mut kps: Vec<Detection>) -> Vec<Detection> {
    kps.sort_by(opencv_order);
    kps.dedup_by(|next, kept| {
        next.kp.x == kept.kp.x
            && next.kp.y == kept.kp.y
            && next.kp.size == kept.kp.size
            && next.kp.angle_deg == kept.kp.angle_deg
    });
    kps.sort_by(|a, b| b.kp.response.total_cmp(&a.kp.response));
    kps
}

/// OpenCV's `retainBest` on a list ordered by response: the `n` strongest, plus any further
/// keypoints tied with the `n`-th (orientations of one extremum share its response). `n == 0`
/// keeps everything, as OpenCV's `nfeatures = 0` does.
pub(crate) fn retain_best(kps: &mut Vec<Detection>, n: usize) {
    if n == 0 || kps.len() <= n {
        return;
    }
    let boundary = kps[n - 1].kp.response;
    let keep = n + kps[n..].iter().take_while(|d| d.kp.response >= boundary).count();
    kps.truncate(keep);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SiftKeypoint;

    fn det(x: f32, y: f32, size: f32, angle_deg: f32, response: f32) -> Detection {
        Detection { kp: SiftKeypoint { x, y, size, angle_deg, response, octave: 0 }, octave: 0, layer: 1 }
    }

    #[test]
    fn duplicates_are_removed_keeping_the_strongest() {
        let kps = vec![
            det(1.0, 2.0, 3.0, 10.0, 0.1),
            det(5.0, 2.0, 3.0, 10.0, 0.3),
            det(1.0, 2.0, 3.0, 10.0, 0.2),
            det(1.0, 2.0, 3.0, 20.0, 0.2),
        ];
        let out = dedup_and_order(kps);
        let got: Vec<(f32, f32, f32)> = out.iter().map(|d| (d.kp.x, d.kp.angle_deg, d.kp.response)).collect();
        assert_eq!(got, vec![(5.0, 10.0, 0.3), (1.0, 10.0, 0.2), (1.0, 20.0, 0.2)]);
    }

    #[test]
    fn order_does_not_depend_on_input_order() {
        let kps: Vec<Detection> = (0..50)
            .map(|i| det((i * 7 % 11) as f32, (i % 3) as f32, 2.0 + (i % 2) as f32, 0.0, (i % 5) as f32))
            .collect();
        let mut rev = kps.clone();
        rev.reverse();
        assert_eq!(dedup_and_order(kps), dedup_and_order(rev));
    }

    #[test]
    fn retain_best_keeps_ties_at_the_boundary() {
        let mut kps = vec![det(0.0, 0.0, 1.0, 0.0, 0.9), det(1.0, 0.0, 1.0, 0.0, 0.5), det(1.0, 0.0, 1.0, 90.0, 0.5)];
        kps.push(det(2.0, 0.0, 1.0, 0.0, 0.1));
        let mut two = kps.clone();
        retain_best(&mut two, 2);
        assert_eq!(two.len(), 3);
        let mut one = kps.clone();
        retain_best(&mut one, 1);
        assert_eq!(one.len(), 1);
        let mut all = kps.clone();
        retain_best(&mut all, 0);
        assert_eq!(all.len(), 4);
    }
}
