//! Flow correctness of rendered and synthetic pairs, the rotation augmentation, determinism
//! and the refusal of the evaluation scene.

mod common;

use common::{bytes, clean, pair, shifted, small, source};
use ref_train::TrainError;
use ref_train::data::{
    CitiesConfig, ConditionsConfig, DataConfig, EVALUATION_SEED, Pair, PairKind, PairSource, RotationWarp,
    flow_colour_error, rotate_pair,
};

fn mean_error(p: &Pair, flow: &[[f32; 2]]) -> f64 {
    flow_colour_error(&p.a, &p.b, flow).map(|e| e.mean).unwrap_or_else(|| panic!("no valid pixel"))
}

/// Sampling `b` at the flow reproduces `a`, and does so better than at any flow shifted by a
/// quarter pixel (so a half-pixel convention slip or a wrong pose fails), and much better than
/// at a 2 px shift.
fn check_colours(p: &Pair, max_mean: f64, what: &str) -> f64 {
    let e = flow_colour_error(&p.a, &p.b, &p.flow).unwrap_or_else(|| panic!("{what}: no valid pixel"));
    assert!(e.mean <= max_mean, "{what}: mean colour error {:.2} > {max_mean} ({e:?})", e.mean);
    for (dx, dy) in [(0.25, 0.0), (-0.25, 0.0), (0.0, 0.25), (0.0, -0.25)] {
        let off = mean_error(p, &shifted(&p.flow, dx, dy));
        assert!(
            off > e.mean,
            "{what}: shifting the flow by ({dx}, {dy}) px lowers the error: {off:.3} <= {:.3}",
            e.mean
        );
    }
    let far = mean_error(p, &shifted(&p.flow, 2.0, 0.0));
    assert!(far > 1.5 * e.mean, "{what}: a 2 px shift gives {far:.2}, the flow {:.2}", e.mean);
    e.mean
}

#[test]
fn rendered_flow_reproduces_colours_and_masks_occlusions() {
    let src = source(DataConfig { synthetic_fraction: 0.0, ..clean() }, 11);
    let (mut occluded, mut out_of_view, mut errors) = (0, 0, Vec::new());
    for i in 0..6 {
        let p = pair(&src, i);
        let PairKind::Rendered(info) = &p.info.kind else { panic!("pair {i} is not rendered") };
        let c = p.info.counts;
        assert_eq!(c.total(), 96 * 96);
        assert_eq!(c.valid as usize, p.flow.iter().filter(|f| !f[0].is_nan()).count());
        assert!(p.flow.iter().all(|f| f[0].is_nan() == f[1].is_nan()));
        assert!(
            p.flow
                .iter()
                .filter(|f| !f[0].is_nan())
                .all(|f| f[0] >= -0.5 && f[0] < 95.5 && f[1] >= -0.5 && f[1] < 95.5)
        );
        assert!(c.valid_fraction() >= 0.3 && c.valid_fraction() < 1.0, "pair {i}: {c:?}");
        let yaw = info.pose_b.heading_deg - info.pose_a.heading_deg;
        assert!(yaw.abs() <= 15.0, "pair {i}: yaw difference {yaw}");
        occluded += c.occluded;
        out_of_view += c.out_of_view;
        errors.push(check_colours(&p, 8.0, &format!("rendered pair {i}")));
    }
    println!("rendered pairs: mean colour error per pair {errors:.2?}; occluded {occluded}, out of view {out_of_view}");
    assert!(occluded > 0, "no pixel was occluded in 6 pairs over a city of buildings");
    assert!(out_of_view > 0);
}

#[test]
fn synthetic_flow_is_the_homography() {
    let src = source(DataConfig { synthetic_fraction: 1.0, ..clean() }, 12);
    let mut errors = Vec::new();
    for i in 0..6 {
        let p = pair(&src, i);
        let PairKind::Synthetic(info) = &p.info.kind else { panic!("pair {i} is not synthetic") };
        // Every valid flow value is the homography of the pixel; NaN exactly where it leaves b
        // (or a shows sky).
        for (k, f) in p.flow.iter().enumerate() {
            let (x, y) = ((k % 96) as f64, (k / 96) as f64);
            let q = info.b_from_a.apply([x, y]);
            let on_b = q.is_some_and(|q| q[0] >= -0.5 && q[1] >= -0.5 && q[0] < 95.5 && q[1] < 95.5);
            if f[0].is_nan() {
                assert!(!on_b || p.info.counts.sky > 0, "pixel {k} lost although it maps onto b at {q:?}");
            } else {
                let q = q.unwrap_or_else(|| panic!("valid flow behind the homography"));
                assert!((f64::from(f[0]) - q[0]).abs() < 1e-3 && (f64::from(f[1]) - q[1]).abs() < 1e-3);
            }
        }
        assert!(p.info.counts.out_of_view > 0 && p.info.counts.valid > 96 * 96 / 3, "{:?}", p.info.counts);
        errors.push(check_colours(&p, 8.0, &format!("synthetic pair {i}")));
    }
    println!("synthetic pairs: mean colour error per pair {errors:.2?}");
}

#[test]
fn an_identity_homography_copies_the_crop_exactly() {
    let mut config = DataConfig { synthetic_fraction: 1.0, ..clean() };
    let s = &mut config.synthetic;
    (s.max_scale, s.max_rotation_deg, s.max_shear, s.max_perspective, s.max_translation) = (1.0, 0.0, 0.0, 0.0, 0.0);
    let p = pair(&source(config, 3), 0);
    assert_eq!(p.a, p.b);
    for (k, f) in p.flow.iter().enumerate() {
        assert_eq!(*f, [(k % 96) as f32, (k / 96) as f32]);
    }
}

#[test]
fn photometric_changes_apply_only_when_enabled() {
    let (noisy, plain) = (source(small(), 4), source(clean(), 4));
    for i in 0..4 {
        let (n, c) = (pair(&noisy, i), pair(&plain, i));
        assert_eq!(n.flow.len(), c.flow.len());
        assert_eq!(common::bytes(&Pair { a: c.a.clone(), b: c.a.clone(), ..c.clone() }).len(), bytes(&c).len());
        assert!(n.b != c.b, "pair {i}: the photometric change did nothing");
        // The geometry does not depend on the photometric settings.
        assert_eq!(
            ref_train::data::encode_flow_npy(&n.flow, 96, 96),
            ref_train::data::encode_flow_npy(&c.flow, 96, 96)
        );
    }
}

/// Flight conditions drawn per view change how the views look (sun, shadows, camera, haze),
/// never where anything is: poses, crops, flow and counts stay those of the plain pair, the
/// pairs stay pure functions of their index, and plain configs do not mention conditions.
#[test]
fn flight_conditions_change_the_look_and_not_the_geometry() {
    let lit_config = DataConfig { conditions: ConditionsConfig::random(), ..clean() };
    let (plain, lit) = (source(clean(), 21), source(lit_config.clone(), 21));
    let mean =
        |img: &ref_features::RgbImage| img.data.iter().map(|&v| f64::from(v)).sum::<f64>() / img.data.len() as f64;
    let (mut rendered, mut synthetic, mut brightness_changes) = (0, 0, Vec::new());
    for i in 0..8 {
        let (p, l) = (pair(&plain, i), pair(&lit, i));
        assert_eq!(bytes(&l), bytes(&pair(&lit, i)), "pair {i}: not deterministic");
        assert_eq!(
            ref_train::data::encode_flow_npy(&p.flow, 96, 96),
            ref_train::data::encode_flow_npy(&l.flow, 96, 96),
            "pair {i}: the flow moved"
        );
        assert_eq!(p.info.counts, l.info.counts);
        assert!(p.a != l.a && p.b != l.b, "pair {i}: the conditions changed nothing");
        match (&p.info.kind, &l.info.kind) {
            (PairKind::Rendered(pi), PairKind::Rendered(li)) => {
                rendered += 1;
                assert_eq!((pi.pose_a, pi.pose_b, pi.crop_a, pi.crop_b), (li.pose_a, li.pose_b, li.crop_a, li.crop_b));
                assert!(pi.conditions_a.is_none() && pi.conditions_b.is_none());
                let (ca, cb) = (li.conditions_a.as_ref(), li.conditions_b.as_ref());
                assert!(ca.is_some() && cb.is_some() && ca != cb, "pair {i}: each view draws its own conditions");
            }
            (PairKind::Synthetic(pi), PairKind::Synthetic(li)) => {
                synthetic += 1;
                assert_eq!((pi.pose, pi.crop_a, pi.b_from_a), (li.pose, li.crop_a, li.b_from_a));
                assert!(pi.conditions.is_none() && li.conditions.is_some());
            }
            _ => panic!("pair {i}: another kind of pair"),
        }
        brightness_changes.push(mean(&l.a) - mean(&p.a));
    }
    println!("lit minus plain mean brightness of a: {brightness_changes:.1?}");
    assert!(rendered > 0 && synthetic > 0, "{rendered} rendered, {synthetic} synthetic");
    let json = |c: &DataConfig| serde_json::to_string(c).unwrap_or_else(|e| panic!("{e}"));
    assert!(!json(&clean()).contains("conditions"), "plain configs stay as they were");
    assert!(json(&lit_config).contains("\"conditions\""));
    // A ramp over many pairs leaves the first pairs plain; over one pair, none.
    let ramped = |ramp_pairs| {
        source(DataConfig { conditions: ConditionsConfig { ramp_pairs, ..ConditionsConfig::random() }, ..clean() }, 21)
    };
    let (long, short) = (ramped(1 << 40), ramped(1));
    for i in 0..3 {
        assert_eq!(bytes(&pair(&long, i)), bytes(&pair(&plain, i)), "pair {i}: the ramp has not started");
        assert_eq!(bytes(&pair(&short, i)), bytes(&pair(&lit, i)), "pair {i}: the ramp is over");
    }
    // A bad range is refused when the source is made, naming the field.
    let bad = DataConfig {
        conditions: ConditionsConfig { exposure_ev: [1.0, -1.0], ..ConditionsConfig::random() },
        ..clean()
    };
    let e = PairSource::new(bad, 1).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("conditions.exposure_ev"), "{e}");
}

#[test]
fn a_quarter_turn_rotates_b_and_the_flow_exactly() {
    let src = source(clean(), 5);
    for i in 0..2 {
        let base = pair(&src, i);
        let mut p = base.clone();
        rotate_pair(&mut p, &RotationWarp { angle_deg: 90.0, shear: 0.0, perspective: [0.0, 0.0] })
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.b, base.b.rot90_ccw(), "pair {i}: 90 degrees counter-clockwise is numpy's rot90");
        for (f, g) in base.flow.iter().zip(&p.flow) {
            if f[0].is_nan() {
                assert!(g[0].is_nan());
            } else {
                // Input pixel (X, Y) of a square W image lands on (Y, W - 1 - X).
                assert!((g[0] - f[1]).abs() < 1e-3 && (g[1] - (95.0 - f[0])).abs() < 1e-3, "{f:?} -> {g:?}");
            }
        }
        assert_eq!(p.info.counts, base.info.counts, "a quarter turn of a square keeps every point");
    }
}

#[test]
fn rotation_augmentation_turns_b_and_keeps_the_flow_consistent() {
    let (plain, rord) = (
        source(clean(), 6),
        source(
            DataConfig { rotation: DataConfig::preset("rord").map(|c| c.rotation).unwrap_or_default(), ..clean() },
            6,
        ),
    );
    let mut angles = Vec::new();
    let (mut errors, mut lost) = (Vec::new(), 0);
    for i in 0..8 {
        let (p, r) = (pair(&plain, i), pair(&rord, i));
        assert_eq!(p.a, r.a, "pair {i}: the recipes share a");
        let rotation = r.info.rotation.unwrap_or_else(|| panic!("pair {i}: no rotation recorded"));
        assert!(p.info.rotation.is_none());
        angles.push(rotation.warp.angle_deg);
        // The rotated flow is the recorded warp of the unrotated one.
        for (f, g) in p.flow.iter().zip(&r.flow) {
            if g[0].is_nan() {
                continue;
            }
            assert!(!f[0].is_nan(), "pair {i}: rotation created a correspondence");
            let q = rotation.new_b_from_b.apply([f64::from(f[0]), f64::from(f[1])]).unwrap_or([f64::NAN; 2]);
            assert!((f64::from(g[0]) - q[0]).abs() < 1e-3 && (f64::from(g[1]) - q[1]).abs() < 1e-3);
            // And its angle about the centre is the drawn one, within the shear and perspective.
            let c = 47.5;
            let turn = (-(f64::from(g[1]) - c)).atan2(f64::from(g[0]) - c)
                - (-(f64::from(f[1]) - c)).atan2(f64::from(f[0]) - c);
            let diff = (turn.to_degrees() - rotation.warp.angle_deg).rem_euclid(360.0);
            let diff = diff.min(360.0 - diff);
            if (f64::from(f[0]) - c).hypot(f64::from(f[1]) - c) > 20.0 {
                assert!(
                    diff < 12.0,
                    "pair {i}: point turned {:.1} deg, drawn {:.1}",
                    turn.to_degrees(),
                    rotation.warp.angle_deg
                );
            }
        }
        assert!(r.info.counts.valid <= p.info.counts.valid && r.info.counts.total() == p.info.counts.total());
        lost += p.info.counts.valid - r.info.counts.valid;
        // A second bilinear resampling of b blurs it: the error may grow, by a bounded amount.
        let before = mean_error(&p, &p.flow);
        let after = check_colours(&r, 1.5 * before + 1.0, &format!("rotated pair {i}"));
        errors.push((before, after));
    }
    println!("rotated pairs: angles {angles:.1?}, mean colour error before and after {errors:.2?}");
    assert!(lost > 0, "rotating b never moved a correspondence off it");
    assert!(angles.iter().all(|a| (0.0..360.0).contains(a)));
    assert!(angles.iter().any(|&a| a > 90.0 && a < 270.0), "angles should cover the circle: {angles:?}");
}

#[test]
fn pairs_are_pure_functions_of_config_seed_and_index() {
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap_or_else(|e| panic!("{e}"));
    let three = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap_or_else(|e| panic!("{e}"));
    let config = DataConfig { rotation: DataConfig::preset("rord").map(|c| c.rotation).unwrap_or_default(), ..small() };
    let first: Vec<Vec<u8>> = one.install(|| {
        let s = source(config.clone(), 7);
        (0..4).map(|i| bytes(&pair(&s, i))).collect()
    });
    // Another source, more threads, the opposite order.
    let second: Vec<Vec<u8>> = three.install(|| {
        let s = source(config.clone(), 7);
        let mut v: Vec<(u64, Vec<u8>)> = (0..4).rev().map(|i| (i, bytes(&pair(&s, i)))).collect();
        v.sort();
        v.into_iter().map(|(_, b)| b).collect()
    });
    assert!(first == second, "the same config, seed and index gave different bytes");
    let s8 = source(config.clone(), 8);
    for (i, b) in first.iter().enumerate() {
        assert!(*b != bytes(&pair(&s8, i as u64)), "pair {i} is the same under another seed");
    }
    assert!(first[0] != first[1], "pairs 0 and 1 are the same");
}

#[test]
fn the_evaluation_scene_seed_is_refused() {
    assert_eq!(EVALUATION_SEED, 0, "the default scene is the city with seed 0");
    for seeds in [vec![EVALUATION_SEED], vec![3, 4, EVALUATION_SEED]] {
        let config = DataConfig { cities: CitiesConfig { seeds, ..small().cities }, ..small() };
        match PairSource::new(config, 1) {
            Err(e @ TrainError::EvaluationSeed { seed: 0 }) => assert!(e.to_string().contains("evaluation")),
            other => panic!("expected the evaluation seed to be refused, got {other:?}"),
        }
    }
    for name in ["ref", "rord"] {
        let config = DataConfig::preset(name).unwrap_or_else(|| panic!("no preset {name}"));
        assert!(!config.cities.seeds.contains(&EVALUATION_SEED));
        config.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    assert!(DataConfig::preset("ref").is_some_and(|c| !c.rotation.enabled && c.rendered.max_yaw_diff_deg <= 15.0));
    assert!(DataConfig::preset("rord").is_some_and(|c| c.rotation.enabled));
}
