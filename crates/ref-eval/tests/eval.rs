//! The benchmark end to end on the tiny rendered dataset of the capture tests (brown: 8
//! cameras x 30 poses, yellow: 4 queries, 64 x 48), with a simple patch extractor standing in
//! for a real method: outputs, determinism, the cache, and the errors a user can cause.

use std::path::Path;

use ref_capture::dataset::{Quiet, render_trajectory};
use ref_capture::truth::{OverlapConfig, write_ground_truth};
use ref_eval::cache::FeatureCache;
use ref_eval::protocol::Benchmark;
use ref_eval::{EvalConfig, MethodSpec, Protocol, Quiet as QuietEval, evaluate};
use ref_features::{Error, FeatureExtractor, Features, Keypoint, RgbImage};
use ref_testkit::fixture;

/// The 5x5 grey patch about `(x, y)` minus its mean, at unit length, and its contrast (the
/// length before); `None` when the contrast is under 20.
fn patch(g: &[f32], w: usize, x: usize, y: usize) -> Option<(Vec<f32>, f32)> {
    let mut d: Vec<f32> = (0..25).map(|k| g[(y + k / 5 - 2) * w + x + k % 5 - 2]).collect();
    let mean = d.iter().sum::<f32>() / 25.0;
    d.iter_mut().for_each(|v| *v -= mean);
    let n = d.iter().map(|v| v * v).sum::<f32>().sqrt();
    if n < 20.0 {
        return None;
    }
    d.iter_mut().for_each(|v| *v /= n);
    Some((d, n))
}

/// Keypoints on a 2 px grid where the 5x5 patch has contrast, described by the patch itself
/// (grey values minus their mean, unit length): not rotation invariant, but it matches
/// unrotated views of the same ground.
struct Patches(&'static str);

impl FeatureExtractor for Patches {
    fn method(&self) -> &str {
        self.0
    }
    fn fingerprint(&self) -> String {
        format!("patches-5x5-{}", self.0)
    }
    fn descriptor_dim(&self) -> usize {
        25
    }
    fn extract(&self, img: &RgbImage) -> Result<Features, Error> {
        let g = img.to_gray_f32();
        let w = img.width as usize;
        let mut f = Features::empty([img.width, img.height], 25);
        for y in (2..img.height as usize - 2).step_by(2) {
            for x in (2..w - 2).step_by(2) {
                let Some((d, n)) = patch(&g, w, x, y) else { continue };
                f.keypoints.push(Keypoint { x: x as f32, y: y as f32, scale: 5.0 });
                f.scores.push(n);
                f.descriptors.extend(d);
            }
        }
        Ok(f)
    }
}

/// What [`GridPatches`] describes its keypoints with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Described {
    /// The 5x5 patch, as [`Patches`] does (flat patches by one fixed unit vector).
    Patch,
    /// Random unit vectors (seeded by the image and the keypoint): no information at all.
    Random,
}

/// Keypoints on a fixed 2 px grid whatever the image shows (so their positions say nothing
/// about the place), described as `Described` says. (Descriptors merely shuffled within each
/// image keep the image's set of descriptors: shuffled so, they still found 3 of the 4 places at
/// yaw 0 on this fixture when measured, so they are not a control without information.)
struct GridPatches(Described);

impl FeatureExtractor for GridPatches {
    fn method(&self) -> &str {
        match self.0 {
            Described::Patch => "grid-patch",
            Described::Random => "grid-random",
        }
    }
    fn fingerprint(&self) -> String {
        self.method().to_string()
    }
    fn descriptor_dim(&self) -> usize {
        25
    }
    fn extract(&self, img: &RgbImage) -> Result<Features, Error> {
        let g = img.to_gray_f32();
        let w = img.width as usize;
        let mut f = Features::empty([img.width, img.height], 25);
        for y in (2..img.height as usize - 2).step_by(2) {
            for x in (2..w - 2).step_by(2) {
                let d = patch(&g, w, x, y)
                    .map_or_else(|| (0..25).map(|k| if k == 0 { 1.0 } else { 0.0 }).collect(), |(d, _)| d);
                f.keypoints.push(Keypoint { x: x as f32, y: y as f32, scale: 5.0 });
                f.scores.push(1.0);
                f.descriptors.extend(d);
            }
        }
        let mut state =
            img.data.iter().fold(0x9e37_79b9_7f4a_7c15u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3));
        let mut next = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            state >> 33
        };
        match self.0 {
            Described::Patch => {}
            Described::Random => {
                for d in f.descriptors.chunks_exact_mut(25) {
                    d.iter_mut().for_each(|v| *v = next() as f32 / (1u64 << 31) as f32 - 0.5);
                    let norm = d.iter().map(|v| v * v).sum::<f32>().sqrt();
                    d.iter_mut().for_each(|v| *v /= norm);
                }
            }
        }
        Ok(f)
    }
}

fn dataset(dir: &Path) {
    let f = fixture::fixture();
    render_trajectory(&fixture::job(&f, dir, false), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    render_trajectory(&fixture::job(&f, dir, true), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    write_ground_truth(dir, "yellow", &f.surface, &OverlapConfig::default()).unwrap_or_else(|e| panic!("{e}"));
}

/// The fixture's dataset rendered under `tmp`, opened with a test configuration: 1000 RANSAC
/// iterations (not 10000) keep the wrong pairs cheap in a debug-profile test.
fn tiny(tmp: &Path) -> (Benchmark, EvalConfig) {
    let ds = tmp.join("tiny");
    dataset(&ds);
    let cfg = EvalConfig {
        ransac: ref_match::RansacConfig { threshold_px: 3.0, max_iterations: 1000, ..Default::default() },
        ..EvalConfig::default()
    };
    (Benchmark::open(&ds, &cfg).unwrap_or_else(|e| panic!("{e}")), cfg)
}

#[test]
fn evaluation_writes_deterministic_results_and_reuses_the_cache() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (bench, cfg) = tiny(tmp.path());
    assert_eq!(bench.queries.len(), 4);
    assert_eq!(bench.angles.len(), 8);
    assert!(bench.angles.iter().all(|a| a.references.len() == 30));
    let cache = FeatureCache::new(tmp.path().join("cache"));
    let a = Patches("patch-a");
    let b = Patches("patch-b");
    let single = MethodSpec::new("patch-a", vec![&a]);
    let (r1, info1) = evaluate(&bench, &single, &cache, &cfg, 2, &QuietEval).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(info1.cache[0].extracted, 4 + 8 * 30);
    assert_eq!(r1.pairs_scored, 4 * 8 * 30);
    assert_eq!(r1.rows.len(), 9);
    assert_eq!(r1.rows[8].label, "mean");
    // Unrotated views of a textured ground: the patch matcher finds the right place at yaw 0.
    let yaw0 = r1.rows[0].recall_at[&1];
    assert!(yaw0 >= 75.0, "recall@1 at yaw 0 is {yaw0}");
    for row in &r1.rows {
        let v: Vec<f64> = row.recall_at.values().copied().collect();
        assert!(v.windows(2).all(|w| w[0] <= w[1]), "recall@N must grow with N: {v:?}");
    }
    // Second run: everything from the cache, the same bytes, with 1 thread.
    let (r2, info2) = evaluate(&bench, &single, &cache, &cfg, 1, &QuietEval).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(info2.cache[0].extracted, 0);
    assert_eq!(info2.cache[0].reused, 4 + 8 * 30);
    // Damaged entries are recomputed, not used: a flipped byte in one (its checksum), another
    // image's entry copied over a second (its image sha256), and the results are unchanged.
    let entry = |k: usize| cache.entry(&a, &bench.queries[k].image.sha256);
    let mut bytes = std::fs::read(entry(0)).unwrap_or_else(|e| panic!("{e}"));
    let k = bytes.len() - 5;
    bytes[k] ^= 0x10;
    std::fs::write(entry(0), &bytes).unwrap_or_else(|e| panic!("{e}"));
    std::fs::copy(entry(1), entry(2)).unwrap_or_else(|e| panic!("{e}"));
    let (r3, info3) = evaluate(&bench, &single, &cache, &cfg, 1, &QuietEval).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((info3.cache[0].repaired, info3.cache[0].extracted), (2, 2), "{:?}", info3.cache[0]);
    assert_eq!(r3.rows, r2.rows);
    let out1 = tmp.path().join("r1");
    let out2 = tmp.path().join("r2");
    ref_eval::report::write_results(&out1, &r1, &info1).unwrap_or_else(|e| panic!("{e}"));
    ref_eval::report::write_results(&out2, &r2, &info2).unwrap_or_else(|e| panic!("{e}"));
    for f in ["recall.json", "recall.csv", "recall.md"] {
        assert_eq!(std::fs::read(out1.join(f)).ok(), std::fs::read(out2.join(f)).ok(), "{f} differs between runs");
    }
    let md = std::fs::read_to_string(out1.join("recall.md")).unwrap_or_default();
    assert!(md.contains("| Method | 0° | 15° | 30° | 45° | 60° | 75° | 90° | 180° | mean |"), "{md}");
    assert!(md.contains("| Recall@1 within 10 m |") && md.contains("In brackets: 95 %"), "{md}");
    // Every figure has a 95 % interval holding it; the mean's comes from the bootstrap.
    for row in &r1.rows {
        for (n, v) in &row.recall_at {
            let ci = row.recall_at_ci95[n];
            assert!(ci.lo <= *v && *v <= ci.hi && ci.lo < ci.hi, "{}: recall@{n} {v} outside {ci:?}", row.label);
        }
        for (d, by_n) in &row.recall_within_m {
            for (n, v) in by_n {
                let ci = row.recall_within_m_ci95[d][n];
                assert!(ci.lo <= *v && *v <= ci.hi, "{}: within {d} m @{n} {v} outside {ci:?}", row.label);
            }
        }
        // Farther thresholds recall at least as much.
        assert!(row.recall_within_m["10"].iter().all(|(n, v)| *v <= row.recall_within_m["25"][n]));
    }
    assert!(r1.rows[8].ci95_method.contains("bootstrap over 4 queries"), "{}", r1.rows[8].ci95_method);
    assert!(r1.rows[0].ci95_method.starts_with("wilson"), "{}", r1.rows[0].ci95_method);
    // The top-1 ground distance is the one between the two cameras' centres on the ground.
    for r in &r1.retrievals {
        let q = bench.queries.iter().find(|q| q.image.image_index == r.query_index).map(|q| &q.image);
        let a = bench.angles.iter().find(|a| Some(a.yaw_deg) == r.yaw_deg);
        let top = r.top.first().zip(a).and_then(|(t, a)| a.references.iter().find(|i| i.image_index == t.1));
        let (Some(q), Some(top)) = (q, top) else { panic!("retrieval {r:?} names no benchmark image") };
        let d = top.camera_in_world - q.camera_in_world;
        let expected = d.x.hypot(d.z);
        assert_eq!(r.top1_ground_distance_m, Some(expected));
        assert_eq!(r.first_within_m_rank.get("25") == Some(&1), expected <= 25.0);
    }
    let back = ref_eval::report::read_results(&out1.join("recall.json")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back, r1);
    // The ensemble of two extractors and the pooled protocol run too.
    let ens = MethodSpec::new("patch-a+patch-b", vec![&a, &b]);
    let (re, _) = evaluate(&bench, &ens, &cache, &cfg, 2, &QuietEval).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(re.extractors.len(), 2);
    let pooled = EvalConfig { protocol: Protocol::Pooled, ..cfg.clone() };
    let (rp, _) = evaluate(&bench, &single, &cache, &pooled, 2, &QuietEval).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rp.rows.len(), 1);
    assert_eq!(rp.pairs_scored, 4 * 240);
    // A figure of several results: one legend entry each, and PNG and PDF renderings.
    let f = ref_eval::plot::recall_figure(&[r1.clone(), re.clone()], "Recall@1 on tiny", "query yellow")
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(f.svg.contains(&format!("{} (mean", r1.method)) && f.svg.contains(&format!("{} (mean", re.method)));
    assert!(f.png(1.0).unwrap_or_default().starts_with(b"\x89PNG"));
    assert!(f.pdf().unwrap_or_default().starts_with(b"%PDF-"));
}

#[test]
fn descriptors_without_information_give_chance_level_recall() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (bench, cfg) = tiny(tmp.path());
    let cache = FeatureCache::new(tmp.path().join("cache"));
    let run = |x: &dyn FeatureExtractor| {
        let spec = MethodSpec::new(x.method(), vec![x]);
        evaluate(&bench, &spec, &cache, &cfg, 2, &QuietEval).unwrap_or_else(|e| panic!("{e}")).0
    };
    let [own, random] = [Described::Patch, Described::Random].map(|d| run(&GridPatches(d)));
    for r in [&own, &random] {
        let (zero, mean) = (&r.rows[0].recall_at, &r.rows[8].recall_at);
        eprintln!("{}: Recall@1/5 at yaw 0 {}/{} %, mean {}/{} %", r.method, zero[&1], zero[&5], mean[&1], mean[&5]);
    }
    assert_eq!(random.rows[8].label, "mean");
    // Random descriptors: retrieval is a guess. 30 references per angle, at most 5 of them
    // within +-2 indices of the query: chance is at most 5/30 = 16.7 % of the 32 retrievals
    // (about 5); 12 or more right (37.5 %) would happen by chance with probability under 0.5 %.
    let mean = random.rows[8].recall_at[&1];
    assert!(mean < 37.5, "random descriptors: mean Recall@1 {mean} %");
    // The control, the same keypoints with their own descriptors (which are not rotation
    // invariant): at yaw 0 they find places (2 of the 4 queries here), where the random ones
    // find none, and all four places are among their five best.
    assert!(own.rows[0].recall_at[&1] >= 50.0, "control: {:?}", own.rows[0].recall_at);
    assert_eq!(own.rows[0].recall_at[&5], 100.0, "control: {:?}", own.rows[0].recall_at);
    assert!(random.rows[0].recall_at[&1] < own.rows[0].recall_at[&1]);
}

#[test]
fn missing_parts_and_foreign_cache_files_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("tiny");
    let f = fixture::fixture();
    render_trajectory(&fixture::job(&f, &ds, false), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    let cfg = EvalConfig::default();
    // Only brown rendered: no query trajectory.
    let e = Benchmark::open(&ds, &cfg).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("no query trajectory"), "{e}");
    render_trajectory(&fixture::job(&f, &ds, true), &Quiet).unwrap_or_else(|e| panic!("{e}"));
    // Yellow without its ground truth.
    let e = Benchmark::open(&ds, &cfg).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("ground_truth.json"), "{e}");
    write_ground_truth(&ds, "yellow", &f.surface, &OverlapConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    // An angle the rig does not have.
    let e = Benchmark::open(&ds, &EvalConfig { angles_deg: vec![0.0, 20.0], ..cfg.clone() })
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("no camera yawed 20"), "{e}");
    // A cache entry holding another method's features is refused, naming the file.
    let bench = Benchmark::open(&ds, &cfg).unwrap_or_else(|e| panic!("{e}"));
    let cache = FeatureCache::new(tmp.path().join("cache"));
    let a = Patches("patch-a");
    let img = &bench.queries[0].image;
    let entry = cache.entry(&a, &img.sha256);
    let other = Patches("patch-b");
    let feats = other
        .extract(&ref_eval::cache::read_image(&ds.join(&img.path)).unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"));
    let bytes =
        ref_features::to_bytes("patch-b", &other.fingerprint(), &img.path, &feats).unwrap_or_else(|e| panic!("{e}"));
    ref_dataset_format::write_atomic(&entry, &bytes).unwrap_or_else(|e| panic!("{e}"));
    let spec = MethodSpec::new("patch-a", vec![&a]);
    let e = evaluate(&bench, &spec, &cache, &cfg, 1, &QuietEval).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("holds patch-b features") && e.contains(&entry.display().to_string()), "{e}");
    // Bad settings.
    let e = evaluate(&bench, &spec, &cache, &EvalConfig { recall_at: vec![0], ..cfg }, 1, &QuietEval)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("recall_at"), "{e}");
}

#[test]
fn rotated_mma_on_rendered_and_homography_pairs() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("tiny");
    dataset(&ds);
    let pairs = ref_eval::mma::rendered_pairs(&ds, 2, 0.0).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(pairs.len(), 2);
    // An HPatches-style folder: the same image twice with the identity homography.
    let hp = tmp.path().join("v_same");
    std::fs::create_dir_all(&hp).unwrap_or_else(|e| panic!("{e}"));
    let img = &pairs[0].query;
    let bytes =
        ref_dataset_format::image::encode_png_rgb8(&img.data, img.width, img.height).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(hp.join("1.png"), &bytes).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(hp.join("2.png"), &bytes).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(hp.join("H_1_2"), "1 0 0\n0 1 0\n0 0 1\n").unwrap_or_else(|e| panic!("{e}"));
    let mut all = ref_eval::mma::hpatches_pairs(&hp).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(all.len(), 1);
    let cfg = ref_eval::mma::MmaConfig { angles_deg: vec![0.0, 90.0], ..Default::default() };
    // The same image under the identity: every match is exact at 0 degrees.
    let same =
        ref_eval::mma::rotated_mma(&Patches("patch-a"), &all, &cfg, &QuietEval).unwrap_or_else(|e| panic!("{e}"));
    assert!(same.rows[0].mma[0] > 0.99, "identity pair MMA@1px: {}", same.rows[0].mma[0]);
    all.extend(pairs);
    let r = ref_eval::mma::rotated_mma(&Patches("patch-a"), &all, &cfg, &QuietEval).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.rows.len(), 2);
    let at = |row: usize, t: usize| r.rows[row].mma[t];
    // Unrotated: most matches are right within 3 px; the patch descriptor is not rotation
    // invariant, so at 90 degrees it fails.
    assert!(at(0, 2) > 0.3, "MMA@3px at 0 degrees: {}", at(0, 2));
    assert!(at(1, 2) < at(0, 2), "rotation should hurt a non-invariant descriptor");
    // MMA grows with the threshold.
    assert!(r.rows[0].mma.windows(2).all(|w| w[0] <= w[1] + 1e-12));
    assert!(ref_eval::mma::hpatches_pairs(&tmp.path().join("nothing")).is_err());
    // The results and their figure: the 1, 3, 5 and 10 px curves of both kinds, in three formats.
    let out = tmp.path().join("mma-out");
    ref_eval::mma::write_results(&out, &r).unwrap_or_else(|e| panic!("{e}"));
    for f in ["mma.json", "mma.csv", "mma.svg", "mma.png", "mma.pdf"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let svg = std::fs::read_to_string(out.join("mma.svg")).unwrap_or_default();
    for label in ["1 px, matches", "3 px, RANSAC inliers", "10 px, matches"] {
        assert!(svg.contains(label), "{label}");
    }
    assert!(!svg.contains("2 px, matches"), "only the four usual thresholds are drawn");
}
