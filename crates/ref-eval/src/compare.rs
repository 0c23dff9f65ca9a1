//! Two runs of the benchmark side by side: which retrieval decisions differ, and how far the
//! features of one run are from the other's.
//!
//! This is the measure a reduced-precision path (`--precision bf16`) is held to against fp32,
//! one verifier against another, or a changed extractor against the old one: on the same
//! dataset, every retrieval (query, yaw) of run `a` is paired with run `b`'s, and the changes
//! are counted (the top-1 reference, the top-10 ranking, correctness at each N of Recall@N).
//! [`feature_drift`] pairs two feature-cache folders image by image (by the image sha256 each
//! entry records) and measures [`FeatureDrift`] over the whole set.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use ref_features::FeatureDrift;

use crate::EvalError;
use crate::metrics::Retrieval;
use crate::run::EvalResult;

/// A retrieval's key: query index and yaw (`None` in the pooled protocol), the yaw as bits so
/// it orders and compares exactly.
type Key = (Option<u64>, u32);

fn key(r: &Retrieval) -> Key {
    (r.yaw_deg.map(f64::to_bits), r.query_index)
}

/// Recall@N of one run over a group of retrievals, in percent.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GroupChange {
    /// `"0"`, `"15"`, ... (degrees), `"pooled"`, or `"all"` for every retrieval.
    pub label: String,
    /// Retrievals present in both runs.
    pub retrievals: usize,
    /// Retrievals whose top-1 reference differs.
    pub top1_changed: usize,
    /// Recall@N (percent) of `a` and of `b` over these retrievals, keyed by N.
    pub recall_a: BTreeMap<usize, f64>,
    pub recall_b: BTreeMap<usize, f64>,
    /// Retrievals correct at N in `b` but not in `a` (gained) and the reverse (lost).
    pub gained: BTreeMap<usize, usize>,
    pub lost: BTreeMap<usize, usize>,
}

/// One retrieval whose top-1 reference differs between the runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChangedRetrieval {
    pub query_index: u32,
    pub yaw_deg: Option<f64>,
    /// Top-1 `(camera, image index, inliers)` of each run.
    pub top1_a: Option<(String, u32, u32)>,
    pub top1_b: Option<(String, u32, u32)>,
    /// Whether each run's top-1 is correct (within the index tolerance).
    pub correct_a: bool,
    pub correct_b: bool,
}

/// How the retrieval decisions of run `b` differ from run `a`'s.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DecisionChange {
    pub method_a: String,
    pub method_b: String,
    pub dataset: String,
    /// Retrievals present in only one run (another query set or angle list).
    pub only_in_a: usize,
    pub only_in_b: usize,
    /// Retrievals whose top-10 list `(camera, image index)` differs in any place.
    pub ranking_changed: usize,
    /// Retrievals with the same top-1 reference but another inlier count for it.
    pub top1_inliers_changed: usize,
    /// Per angle (in `a`'s order), then `all`.
    pub groups: Vec<GroupChange>,
    /// Every retrieval whose top-1 reference differs, in `a`'s order.
    pub changed: Vec<ChangedRetrieval>,
}

impl DecisionChange {
    /// The `all` group.
    pub fn all(&self) -> &GroupChange {
        // `compare_decisions` always ends with it.
        &self.groups[self.groups.len() - 1]
    }
}

/// Whether two runs' decisions can be set side by side: the same dataset and trajectories, and
/// the same protocol and index tolerance (angles and Recall@N lists may differ).
pub(crate) fn comparable(a: &EvalResult, b: &EvalResult) -> Result<(), EvalError> {
    let same = |what: &str, x: &str, y: &str| {
        if x == y {
            Ok(())
        } else {
            Err(EvalError::Config(format!("the runs are of different {what}: `{x}` and `{y}`")))
        }
    };
    same("datasets", &a.dataset, &b.dataset)?;
    same("query trajectories", &a.query_trajectory, &b.query_trajectory)?;
    same("reference trajectories", &a.reference_trajectory, &b.reference_trajectory)?;
    if a.config.index_tolerance != b.config.index_tolerance || a.config.protocol != b.config.protocol {
        return Err(EvalError::Config(format!(
            "the runs use different protocols: {:?} within +-{} and {:?} within +-{}",
            a.config.protocol, a.config.index_tolerance, b.config.protocol, b.config.index_tolerance
        )));
    }
    Ok(())
}

/// `correct` of `n` in percent; 0 for an empty group.
pub(crate) fn percent(correct: usize, n: usize) -> f64 {
    if n == 0 { 0.0 } else { 100.0 * correct as f64 / n as f64 }
}

pub(crate) fn group_label(yaw: Option<f64>) -> String {
    yaw.map_or_else(|| "pooled".to_owned(), |y| format!("{y}"))
}

/// Compares the retrieval decisions of two runs on the same dataset. Refuses runs of two
/// datasets or trajectories, and runs whose protocol settings (angles aside) differ, since
/// their decisions are not comparable.
pub fn compare_decisions(a: &EvalResult, b: &EvalResult) -> Result<DecisionChange, EvalError> {
    comparable(a, b)?;
    let ns: Vec<usize> = a.config.recall_at.iter().copied().filter(|n| b.config.recall_at.contains(n)).collect();
    let by_key: BTreeMap<Key, &Retrieval> = b.retrievals.iter().map(|r| (key(r), r)).collect();
    let a_keys: std::collections::BTreeSet<Key> = a.retrievals.iter().map(key).collect();
    let only_in_b = b.retrievals.iter().filter(|r| !a_keys.contains(&key(r))).count();

    struct Acc {
        label: String,
        n: usize,
        top1_changed: usize,
        correct_a: BTreeMap<usize, usize>,
        correct_b: BTreeMap<usize, usize>,
        gained: BTreeMap<usize, usize>,
        lost: BTreeMap<usize, usize>,
    }
    let new_acc = |label: String| Acc {
        label,
        n: 0,
        top1_changed: 0,
        correct_a: ns.iter().map(|&n| (n, 0)).collect(),
        correct_b: ns.iter().map(|&n| (n, 0)).collect(),
        gained: ns.iter().map(|&n| (n, 0)).collect(),
        lost: ns.iter().map(|&n| (n, 0)).collect(),
    };
    let mut groups: Vec<Acc> = Vec::new();
    let mut all = new_acc("all".into());
    let (mut only_in_a, mut ranking_changed, mut top1_inliers_changed) = (0, 0, 0);
    let mut changed = Vec::new();
    for ra in &a.retrievals {
        let Some(rb) = by_key.get(&key(ra)) else {
            only_in_a += 1;
            continue;
        };
        let label = group_label(ra.yaw_deg);
        let gi = match groups.iter().position(|g| g.label == label) {
            Some(i) => i,
            None => {
                groups.push(new_acc(label));
                groups.len() - 1
            }
        };
        let place = |t: &(String, u32, u32)| (t.0.clone(), t.1);
        let (ta, tb) = (ra.top.first(), rb.top.first());
        let top1_differs = ta.map(place) != tb.map(place);
        if ra.top.iter().map(place).ne(rb.top.iter().map(place)) {
            ranking_changed += 1;
        }
        if !top1_differs && ta.map(|t| t.2) != tb.map(|t| t.2) {
            top1_inliers_changed += 1;
        }
        if top1_differs {
            changed.push(ChangedRetrieval {
                query_index: ra.query_index,
                yaw_deg: ra.yaw_deg,
                top1_a: ta.cloned(),
                top1_b: tb.cloned(),
                correct_a: ra.correct_at(1),
                correct_b: rb.correct_at(1),
            });
        }
        for acc in [&mut groups[gi], &mut all] {
            acc.n += 1;
            acc.top1_changed += usize::from(top1_differs);
            for &n in &ns {
                let (ca, cb) = (ra.correct_at(n), rb.correct_at(n));
                *acc.correct_a.entry(n).or_default() += usize::from(ca);
                *acc.correct_b.entry(n).or_default() += usize::from(cb);
                *acc.gained.entry(n).or_default() += usize::from(cb && !ca);
                *acc.lost.entry(n).or_default() += usize::from(ca && !cb);
            }
        }
    }
    groups.push(all);
    let pct = |c: &BTreeMap<usize, usize>, n: usize| -> BTreeMap<usize, f64> {
        c.iter().map(|(&k, &v)| (k, percent(v, n))).collect()
    };
    let groups = groups
        .into_iter()
        .map(|g| GroupChange {
            recall_a: pct(&g.correct_a, g.n),
            recall_b: pct(&g.correct_b, g.n),
            label: g.label,
            retrievals: g.n,
            top1_changed: g.top1_changed,
            gained: g.gained,
            lost: g.lost,
        })
        .collect();
    Ok(DecisionChange {
        method_a: a.method.clone(),
        method_b: b.method.clone(),
        dataset: a.dataset.clone(),
        only_in_a,
        only_in_b,
        ranking_changed,
        top1_inliers_changed,
        groups,
        changed,
    })
}

/// [`FeatureDrift`] of one feature folder against another, paired by image.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FolderDrift {
    pub folder_a: PathBuf,
    pub folder_b: PathBuf,
    /// Images with features in only one folder (not compared).
    pub only_in_a: usize,
    pub only_in_b: usize,
    #[serde(flatten)]
    pub drift: FeatureDrift,
}

/// The feature files of a folder by the image sha256 each records.
fn entries_by_image(dir: &Path) -> Result<BTreeMap<String, PathBuf>, EvalError> {
    let rd = std::fs::read_dir(dir).map_err(|e| EvalError::io(dir, format!("cannot list the feature folder: {e}")))?;
    let mut files: Vec<PathBuf> = Vec::new();
    for e in rd {
        let p = e.map_err(|e| EvalError::io(dir, e))?.path();
        if p.extension().is_some_and(|x| x == "safetensors") && p.is_file() {
            files.push(p);
        }
    }
    files.sort();
    let named: Vec<(String, PathBuf)> = files
        .into_par_iter()
        .map(|p| {
            let h = ref_features::read_header(&p)?;
            let sha = h.image_sha256.ok_or_else(|| EvalError::Dataset {
                path: p.clone(),
                problem: "records no image sha256, so it cannot be paired by image (not a feature-cache entry)".into(),
            })?;
            Ok((sha, p))
        })
        .collect::<Result<_, EvalError>>()?;
    let mut out = BTreeMap::new();
    for (sha, p) in named {
        if let Some(first) = out.insert(sha, p.clone()) {
            return Err(EvalError::Dataset {
                path: p,
                problem: format!("holds the features of the same image as {}", first.display()),
            });
        }
    }
    Ok(out)
}

/// Compares every image with features in both folders (feature-cache folders
/// `<cache>/<method>/<fingerprint>/`, or any folders of feature files that record their
/// image's sha256). Deterministic: images are taken in sha256 order.
pub fn feature_drift(a: &Path, b: &Path) -> Result<FolderDrift, EvalError> {
    let (ea, eb) = (entries_by_image(a)?, entries_by_image(b)?);
    let pairs: Vec<(&PathBuf, &PathBuf)> = ea.iter().filter_map(|(s, pa)| eb.get(s).map(|pb| (pa, pb))).collect();
    let per_image: Vec<FeatureDrift> = pairs
        .par_iter()
        .map(|(pa, pb)| {
            let fa = ref_features::read_features(pa)?.features;
            let fb = ref_features::read_features(pb)?.features;
            Ok(FeatureDrift::of([(&fa, &fb)]))
        })
        .collect::<Result<_, EvalError>>()?;
    let mut drift = FeatureDrift::default();
    for d in &per_image {
        drift.merge(d);
    }
    Ok(FolderDrift {
        folder_a: a.to_path_buf(),
        folder_b: b.to_path_buf(),
        only_in_a: ea.len() - pairs.len(),
        only_in_b: eb.keys().filter(|s| !ea.contains_key(*s)).count(),
        drift,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EvalConfig;
    use crate::metrics::retrieval;
    use ref_features::{Features, Keypoint};

    /// 4 queries (indices 0, 10, 20, 30) at 0 and 90 degrees; each query's own index is the
    /// correct reference. `edit` may change a query's ranked list `(camera, index, inliers)`.
    fn run(edit: impl Fn(f64, u32, &mut Vec<(String, u32, u32)>)) -> EvalResult {
        let cfg = EvalConfig { angles_deg: vec![0.0, 90.0], ..EvalConfig::default() };
        let mut retrievals = Vec::new();
        for yaw in [0.0, 90.0] {
            for q in 0..4u32 {
                let mut c = vec![("c".to_string(), 10 * q, 9), ("c".to_string(), 10 * q + 7, 3)];
                edit(yaw, q, &mut c);
                retrievals.push(retrieval(10 * q, Some(yaw), &c, &cfg, |_, _| 0.3, |_, _| Some(1.0)));
            }
        }
        crate::report::tests::fixture(cfg, Vec::new(), retrievals)
    }

    #[test]
    fn a_run_against_itself_changes_nothing() {
        let a = run(|_, _, _| {});
        let d = compare_decisions(&a, &a).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((d.only_in_a, d.only_in_b, d.ranking_changed, d.top1_inliers_changed), (0, 0, 0, 0));
        assert!(d.changed.is_empty());
        let labels: Vec<&str> = d.groups.iter().map(|g| g.label.as_str()).collect();
        assert_eq!(labels, ["0", "90", "all"]);
        let all = d.all();
        assert_eq!((all.retrievals, all.top1_changed), (8, 0));
        assert_eq!((all.recall_a[&1], all.recall_b[&1], all.lost[&1], all.gained[&1]), (100.0, 100.0, 0, 0));
    }

    #[test]
    fn each_kind_of_change_is_counted_where_it_happens() {
        let a = run(|_, _, _| {});
        let b = run(|yaw, q, c| match (yaw as u32, q) {
            // A wrong reference wins: top-1 changed, lost at 1, still correct at 5.
            (90, 1) => {
                c[1].2 = 12;
                c.swap(0, 1);
            }
            // Same top-1, another inlier count.
            (0, 2) => c[0].2 = 8,
            // Same top-1, the second place changes.
            (0, 3) => c[1].1 = 99,
            _ => {}
        });
        let mut b = b;
        b.retrievals.reverse(); // order does not matter
        let d = compare_decisions(&a, &b).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((d.ranking_changed, d.top1_inliers_changed), (2, 1), "{d:?}");
        assert_eq!(d.changed.len(), 1);
        let c = &d.changed[0];
        assert_eq!((c.query_index, c.yaw_deg, c.correct_a, c.correct_b), (10, Some(90.0), true, false));
        assert_eq!(c.top1_b, Some(("c".into(), 17, 12)));
        let g90 = &d.groups[1];
        assert_eq!(
            (g90.label.as_str(), g90.top1_changed, g90.recall_b[&1], g90.lost[&1], g90.lost[&5]),
            ("90", 1, 75.0, 1, 0)
        );
        let g0 = &d.groups[0];
        assert_eq!((g0.top1_changed, g0.recall_b[&1]), (0, 100.0));
        let all = d.all();
        assert_eq!((all.top1_changed, all.recall_a[&1], all.recall_b[&1], all.gained[&1]), (1, 100.0, 87.5, 0));
        // Reversed, the loss is a gain.
        let r = compare_decisions(&b, &a).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((r.all().gained[&1], r.all().lost[&1]), (1, 0));
    }

    #[test]
    fn missing_retrievals_are_counted_and_other_datasets_refused() {
        let a = run(|_, _, _| {});
        let mut b = a.clone();
        b.retrievals.pop();
        let d = compare_decisions(&a, &b).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((d.only_in_a, d.only_in_b, d.all().retrievals), (1, 0, 7));
        let mut other = a.clone();
        other.dataset = "elsewhere".into();
        let e = compare_decisions(&a, &other).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("different datasets") && e.contains("elsewhere"), "{e}");
        let mut tol = a.clone();
        tol.config.index_tolerance = 3;
        assert!(compare_decisions(&a, &tol).is_err());
    }

    fn features(shift: f32) -> Features {
        let mut f = Features::empty([64, 64], 2);
        for i in 0..4 {
            f.keypoints.push(Keypoint { x: 10.0 * i as f32 + shift, y: 5.0, scale: 1.0 });
            f.scores.push(1.0);
            f.descriptors.extend_from_slice(&[1.0, 0.0]);
        }
        f
    }

    fn write(dir: &Path, name: &str, sha: Option<&str>, f: &Features) {
        let bytes = ref_features::to_bytes_of("m", "fp", name, sha, f).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(dir.join(format!("{name}.safetensors")), bytes).unwrap_or_else(|e| panic!("{e}"));
    }

    #[test]
    fn feature_folders_are_paired_by_image_not_by_name() {
        let t = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let (a, b) = (t.path().join("a"), t.path().join("b"));
        for d in [&a, &b] {
            std::fs::create_dir(d).unwrap_or_else(|e| panic!("{e}"));
        }
        write(&a, "x1", Some("s1"), &features(0.0));
        write(&a, "x2", Some("s2"), &features(0.0));
        write(&a, "only", Some("s3"), &features(0.0));
        // Other names (another fingerprint's keys): s1 unchanged, s2 moved by half a pixel.
        write(&b, "y1", Some("s1"), &features(0.0));
        write(&b, "y2", Some("s2"), &features(0.5));
        write(&b, "y4", Some("s4"), &features(0.0));
        let d = feature_drift(&a, &b).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((d.only_in_a, d.only_in_b, d.drift.images), (1, 1, 2));
        assert_eq!((d.drift.same_position, d.drift.within_1px, d.drift.new), (4, 4, 0));
        // A file that cannot be paired is named.
        write(&b, "bare", None, &features(0.0));
        let e = feature_drift(&a, &b).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("bare.safetensors") && e.contains("no image sha256"), "{e}");
    }
}
