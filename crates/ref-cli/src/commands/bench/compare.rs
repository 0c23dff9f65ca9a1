//! `ref-dataset bench compare`: two runs of the benchmark side by side, for the bound a
//! reduced-precision path (`--precision bf16`) or any other change is held to: how many
//! retrieval decisions differ, per angle and in all, and (with `--cache`) how far each
//! extractor's features moved over the whole dataset; `bench spread`: Recall@N over several
//! runs (training seeds), per angle.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::Args;
use serde::Serialize;

use ref_eval::cache::FeatureCache;
use ref_eval::compare::{DecisionChange, FolderDrift, compare_decisions, feature_drift};

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The run compared against: an `eval` output folder (`results/<dataset>/<method>`) or its
    /// `recall.json`.
    pub a: PathBuf,
    /// The run compared with it, on the same dataset.
    pub b: PathBuf,
    /// Feature cache of the runs (`eval --cache`), once for both or twice (`a`'s, then `b`'s):
    /// compares each extractor's features image by image, paired by the image's sha256.
    #[arg(long, num_args = 1..=2)]
    pub cache: Vec<PathBuf>,
    /// List every retrieval whose top-1 reference changed.
    #[arg(long)]
    pub list: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SpreadArgs {
    /// Two or more runs on the same dataset (`eval` output folders or their `recall.json`),
    /// e.g. one network trained with several seeds, each evaluated with `--weights`. A run
    /// evaluated in parts (some angles in one `eval`, the rest in another) is its parts
    /// joined by commas: `a/ref,b/ref`.
    #[arg(required = true, num_args = 2..)]
    pub runs: Vec<PathBuf>,
    /// Print JSON instead of Markdown.
    #[arg(long)]
    pub json: bool,
}

/// `bench spread`: Recall@N over the runs, per angle and over the angles every run has.
pub fn spread(a: &SpreadArgs) -> anyhow::Result<()> {
    let mut runs = Vec::with_capacity(a.runs.len());
    let mut names = Vec::with_capacity(a.runs.len());
    for arg in &a.runs {
        let mut parts = Vec::new();
        let mut files = Vec::new();
        for p in arg.to_string_lossy().split(',').filter(|p| !p.is_empty()) {
            let f = recall_json(Path::new(p));
            parts.push(ref_eval::report::read_results(&f)?);
            files.push(f.display().to_string());
        }
        runs.push(parts);
        names.push(files.join(" + "));
    }
    let s = ref_eval::spread::spread(&runs)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        for (i, n) in names.iter().enumerate() {
            println!("run {}: {n} ({})", i + 1, s.methods[i]);
        }
        println!();
        print!("{}", ref_eval::spread::markdown(&s));
    }
    Ok(())
}

#[derive(Debug, Serialize)]
struct Report {
    a: PathBuf,
    b: PathBuf,
    decisions: DecisionChange,
    /// Per extractor (in the runs' order), when `--cache` is given.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    features: Vec<ExtractorDrift>,
}

#[derive(Debug, Serialize)]
struct ExtractorDrift {
    method: String,
    #[serde(flatten)]
    drift: FolderDrift,
}

fn recall_json(p: &Path) -> PathBuf {
    if p.is_dir() { p.join("recall.json") } else { p.to_path_buf() }
}

pub fn run(a: &CompareArgs) -> anyhow::Result<()> {
    let (pa, pb) = (recall_json(&a.a), recall_json(&a.b));
    let ra = ref_eval::report::read_results(&pa)?;
    let rb = ref_eval::report::read_results(&pb)?;
    let decisions = compare_decisions(&ra, &rb).with_context(|| format!("{} and {}", pa.display(), pb.display()))?;
    let mut features = Vec::new();
    if let Some(first) = a.cache.first() {
        let (ca, cb) = (FeatureCache::new(first), FeatureCache::new(a.cache.last().unwrap_or(first)));
        if ra.extractors.len() != rb.extractors.len()
            || ra.extractors.iter().zip(&rb.extractors).any(|(x, y)| x.method != y.method)
        {
            crate::exit::usage!(
                "--cache: the runs' extractors differ ({} against {}), so their features cannot be paired",
                names(&ra.extractors),
                names(&rb.extractors)
            );
        }
        for (xa, xb) in ra.extractors.iter().zip(&rb.extractors) {
            let (fa, fb) = (ca.folder(&xa.method, &xa.fingerprint), cb.folder(&xb.method, &xb.fingerprint));
            for f in [&fa, &fb] {
                if !f.is_dir() {
                    return Err(anyhow::Error::new(ref_eval::EvalError::Dataset {
                        path: f.clone(),
                        problem: format!("no {} features of the run in this cache", xa.method),
                    }));
                }
            }
            features.push(ExtractorDrift { method: xa.method.clone(), drift: feature_drift(&fa, &fb)? });
        }
    }
    let r = Report { a: pa, b: pb, decisions, features };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print!("{}", text(&r, a.list));
    }
    Ok(())
}

fn names(x: &[ref_eval::run::ExtractorRecord]) -> String {
    x.iter().map(|e| e.method.as_str()).collect::<Vec<_>>().join("+")
}

fn text(r: &Report, list: bool) -> String {
    use std::fmt::Write as _;
    let d = &r.decisions;
    let mut s = String::new();
    let all = d.all();
    let _ = writeln!(
        s,
        "{} ({}) against {} ({}), dataset {}: {} retrievals compared{}",
        r.b.display(),
        d.method_b,
        r.a.display(),
        d.method_a,
        d.dataset,
        all.retrievals,
        if d.only_in_a + d.only_in_b > 0 {
            format!(" ({} only in a, {} only in b)", d.only_in_a, d.only_in_b)
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        s,
        "top-1 reference changed: {} of {}; top-10 ranking changed: {}; same top-1 with another inlier count: {}",
        all.top1_changed, all.retrievals, d.ranking_changed, d.top1_inliers_changed
    );
    let ns: Vec<usize> = all.recall_a.keys().copied().collect();
    let _ = write!(s, "\n| angle | retrievals | top-1 changed |");
    for n in &ns {
        let _ = write!(s, " R@{n} a | R@{n} b | gained / lost |");
    }
    let _ = write!(s, "\n|---|---:|---:|");
    for _ in &ns {
        s.push_str("---:|---:|---:|");
    }
    s.push('\n');
    for g in &d.groups {
        let _ = write!(s, "| {} | {} | {} |", g.label, g.retrievals, g.top1_changed);
        for n in &ns {
            let _ = write!(s, " {:.2} | {:.2} | {} / {} |", g.recall_a[n], g.recall_b[n], g.gained[n], g.lost[n]);
        }
        s.push('\n');
    }
    if list && !d.changed.is_empty() {
        s.push_str("\ntop-1 changed (query, yaw: a's top-1 -> b's top-1, camera/index/inliers, correct?):\n");
        for c in &d.changed {
            let t = |x: &Option<(String, u32, u32)>, ok: bool| {
                x.as_ref().map_or_else(
                    || "none".to_owned(),
                    |(cam, i, n)| format!("{cam}/{i}/{n}{}", if ok { " (correct)" } else { "" }),
                )
            };
            let yaw = c.yaw_deg.map_or_else(|| "pooled".to_owned(), |y| format!("{y}"));
            let _ = writeln!(
                s,
                "  query {} at {yaw}: {} -> {}",
                c.query_index,
                t(&c.top1_a, c.correct_a),
                t(&c.top1_b, c.correct_b)
            );
        }
    }
    for e in &r.features {
        let f = &e.drift.drift;
        let _ = writeln!(
            s,
            "\n{} features, {} images{}: keypoints {} (a {}): {} at the same position ({:.2} %), {} moved by at most 1 px, {} new; descriptor cosine min {:.5} mean {:.6}; largest relative score change {:.2e}",
            e.method,
            f.images,
            if e.drift.only_in_a + e.drift.only_in_b > 0 {
                format!(" ({} only in a, {} only in b)", e.drift.only_in_a, e.drift.only_in_b)
            } else {
                String::new()
            },
            f.keypoints_b,
            f.keypoints_a,
            f.same_position,
            100.0 * f.same_position_fraction(),
            f.within_1px,
            f.new,
            f.cosine_min,
            f.cosine_mean,
            f.score_rel_max
        );
    }
    s
}
