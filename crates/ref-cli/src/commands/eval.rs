//! `ref-dataset eval`: the benchmark. `ref-dataset match`: one pair. `ref-dataset mma`: the
//! rotated-pair matching-accuracy study.
//!
//! `eval --method ensemble` evaluates ReF + RoRD pooled as RoRD does; `--method a,b,c`
//! evaluates several and plots them together. Results go to `results/<dataset>/<method>/`
//! (`recall.json`, `recall.csv`, `recall.md`, `run.json`, `matches/`, `strips/`), the plot to
//! `results/<dataset>/recall_vs_angle.png` (every method found there); features are cached in
//! `results/<dataset>/cache/` keyed by image and extractor.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use ref_eval::cache::{FeatureCache, read_image};
use ref_eval::protocol::Benchmark;
use ref_eval::run::EvalResult;
use ref_eval::{EvalConfig, MethodSpec, Protocol};
use ref_features::FeatureExtractor;

use super::extract::{ExtractorArgs, MethodArg, build_extractor};
use crate::output::write_atomic;

/// Weights and settings shared by eval, match and mma.
#[derive(Debug, Args, Clone)]
pub struct MethodArgs {
    /// Methods, comma-separated: ref, rord, r2d2, sift, ensemble (= ref+rord), or `a+b` for
    /// the ensemble of any extractors.
    #[arg(long, default_value = "ensemble")]
    pub method: String,
    /// Weights per network, `NAME=PATH` (repeatable), or one PATH when one network is used
    /// [default: ref and rord use the shipped weights/ref.safetensors and
    /// weights/rord-style.safetensors; r2d2 has none].
    #[arg(long)]
    pub weights: Vec<String>,
    /// Keypoints per image (best scores).
    #[arg(long, default_value_t = 2048)]
    pub top_k: usize,
    /// R2D2 / ReF: one full-resolution level instead of the official pyramid.
    #[arg(long)]
    pub single_scale: bool,
    /// Threads for extraction and matching.
    #[arg(long)]
    pub jobs: Option<usize>,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub methods: MethodArgs,
    /// The dataset rendered by `ref-dataset render` (brown and yellow).
    #[arg(long, default_value = "datasets/default")]
    pub dataset: PathBuf,
    /// Output folder [default: results/<dataset name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Feature cache [default: <out>/cache].
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Yaw angles, comma-separated degrees [default: 0,15,30,45,60,75,90,180].
    #[arg(long, value_delimiter = ',')]
    pub angles: Option<Vec<f64>>,
    /// per-angle (the paper's) or pooled (every camera in one candidate set).
    #[arg(long, value_enum, default_value = "per-angle")]
    pub protocol: ProtocolArg,
    /// Evaluate only the first N queries.
    #[arg(long)]
    pub max_queries: Option<usize>,
    /// Queries (image_index) to draw match pictures and retrieval strips for.
    #[arg(long, value_delimiter = ',', default_value = "")]
    pub viz: Vec<String>,
    /// Candidates in each retrieval strip.
    #[arg(long, default_value_t = 5)]
    pub strip_k: usize,
    /// A JSON file with the full EvalConfig (matching, RANSAC, ensemble, ...); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProtocolArg {
    PerAngle,
    Pooled,
}

struct Bar(ProgressBar);

impl ref_eval::Progress for Bar {
    fn start(&self, stage: &str, total: u64) {
        self.0.reset();
        self.0.set_length(total);
        self.0.set_message(stage.to_string());
    }
    fn inc(&self, n: u64) {
        self.0.inc(n);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

fn bar() -> Bar {
    Bar(ProgressBar::new(0).with_style(
        ProgressStyle::with_template("{msg:>14} [{bar:30}] {pos}/{len}  {per_sec}  ETA {eta_precise}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    ))
}

fn method_arg(name: &str) -> anyhow::Result<MethodArg> {
    Ok(match name {
        "ref" => MethodArg::Ref,
        "rord" => MethodArg::Rord,
        "r2d2" => MethodArg::R2d2,
        "sift" => MethodArg::Sift,
        other => bail!("unknown method `{other}` (ref, rord, r2d2, sift, ensemble, or a+b)"),
    })
}

/// The extractors a method list needs, built once each.
pub struct Methods {
    pub extractors: BTreeMap<String, Box<dyn FeatureExtractor>>,
    /// (method name, extractor names) in the order given.
    pub specs: Vec<(String, Vec<String>)>,
}

impl Methods {
    pub fn build(a: &MethodArgs) -> anyhow::Result<Methods> {
        let mut specs = Vec::new();
        for m in a.method.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let parts: Vec<String> = if m == "ensemble" {
                vec!["ref".into(), "rord".into()]
            } else {
                m.split('+').map(|s| s.trim().to_string()).collect()
            };
            specs.push((m.to_string(), parts));
        }
        if specs.is_empty() {
            bail!("no method given");
        }
        let mut named: BTreeMap<String, PathBuf> = BTreeMap::new();
        let mut bare = Vec::new();
        for w in &a.weights {
            match w.split_once('=') {
                Some((k, v)) => {
                    named.insert(k.to_string(), PathBuf::from(v));
                }
                None => bare.push(PathBuf::from(w)),
            }
        }
        let needed: Vec<String> = {
            let mut v: Vec<String> = specs.iter().flat_map(|s| s.1.clone()).collect();
            v.sort();
            v.dedup();
            v
        };
        let networks: Vec<&String> = needed.iter().filter(|n| *n != "sift").collect();
        if !bare.is_empty() {
            if bare.len() > 1 || networks.len() != 1 {
                bail!(
                    "--weights PATH without a name needs exactly one network among the methods; use --weights NAME=PATH"
                );
            }
            named.insert(networks[0].clone(), bare[0].clone());
        }
        let mut extractors = BTreeMap::new();
        for n in &needed {
            let ea = ExtractorArgs {
                method: method_arg(n)?,
                weights: named.get(n).cloned(),
                top_k: Some(a.top_k),
                single_scale: a.single_scale,
                unpooled: false,
                config: None,
            };
            extractors.insert(n.clone(), build_extractor(&ea).with_context(|| format!("method {n}"))?);
        }
        // A RoRD-style network (R2D2 architecture, our weights) is reported under its own name.
        if extractors.get("rord").is_some_and(|e| e.method() == ref_nets::extractor::RORD_STYLE) {
            for (name, _) in &mut specs {
                if name != "ensemble" {
                    *name = name
                        .split('+')
                        .map(|p| if p == "rord" { ref_nets::extractor::RORD_STYLE } else { p })
                        .collect::<Vec<_>>()
                        .join("+");
                }
            }
        }
        Ok(Methods { extractors, specs })
    }

    pub fn spec(&self, k: usize) -> MethodSpec<'_> {
        let (name, parts) = &self.specs[k];
        MethodSpec {
            name: name.clone(),
            extractors: parts.iter().filter_map(|p| self.extractors.get(p).map(|b| b.as_ref())).collect(),
        }
    }
}

fn dataset_name(p: &Path) -> String {
    p.canonicalize()
        .ok()
        .and_then(|c| c.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "dataset".into())
}

pub fn run(a: &EvalArgs) -> anyhow::Result<()> {
    let mut cfg: EvalConfig = super::extract::read_config(a.config.as_deref())?;
    if let Some(ang) = &a.angles {
        cfg.angles_deg = ang.clone();
    }
    cfg.protocol = match a.protocol {
        ProtocolArg::PerAngle => Protocol::PerAngle,
        ProtocolArg::Pooled => Protocol::Pooled,
    };
    if a.max_queries.is_some() {
        cfg.max_queries = a.max_queries;
    }
    cfg.validate()?;
    let bench =
        Benchmark::open(&a.dataset, &cfg).with_context(|| format!("{}: cannot evaluate", a.dataset.display()))?;
    let methods = Methods::build(&a.methods)?;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("results").join(dataset_name(&a.dataset)));
    let cache = FeatureCache::new(a.cache.clone().unwrap_or_else(|| out.join("cache")));
    let jobs = a.methods.jobs.unwrap_or_else(rayon::current_num_threads);
    let progress = bar();
    for k in 0..methods.specs.len() {
        let spec = methods.spec(k);
        let (result, info) = ref_eval::evaluate(&bench, &spec, &cache, &cfg, jobs, &progress)?;
        let dir = out.join(&spec.name);
        ref_eval::report::write_results(&dir, &result, &info)?;
        draw_viz(&bench, &spec, &cache, &cfg, &result, &dir, &a.viz, a.strip_k)?;
        print!("{}", ref_eval::report::markdown(&result));
        println!(
            "written to {} (extraction {:.1} s, matching {:.1} s, {:.0} pairs/s)\n",
            dir.display(),
            info.extract_s,
            info.score_s,
            info.pairs_per_s
        );
    }
    plot_all(&out)?;
    Ok(())
}

/// Redraws `<out>/recall_vs_angle.png` from every `<out>/*/recall.json`.
fn plot_all(out: &Path) -> anyhow::Result<()> {
    let mut results: Vec<EvalResult> = Vec::new();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(out)
        .with_context(|| out.display().to_string())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    dirs.sort();
    for d in dirs {
        let p = d.join("recall.json");
        if p.is_file() {
            let r = ref_eval::report::read_results(&p)?;
            if r.config.protocol == Protocol::PerAngle {
                results.push(r);
            }
        }
    }
    if !results.is_empty() {
        let title = format!("RECALL@1 ON {}", results[0].dataset);
        ref_eval::plot::write_recall_plot(&out.join("recall_vs_angle.png"), &results, &title)?;
        println!("plot: {}", out.join("recall_vs_angle.png").display());
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn draw_viz(
    bench: &Benchmark,
    spec: &MethodSpec<'_>,
    cache: &FeatureCache,
    cfg: &EvalConfig,
    result: &EvalResult,
    dir: &Path,
    viz: &[String],
    strip_k: usize,
) -> anyhow::Result<()> {
    let wanted: Vec<u32> = viz
        .iter()
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<u32>().with_context(|| format!("--viz: `{s}` is not an image_index")))
        .collect::<anyhow::Result<_>>()?;
    for qi in wanted {
        let q = bench
            .queries
            .iter()
            .find(|q| q.image.image_index == qi)
            .with_context(|| format!("--viz: no query with image_index {qi}"))?;
        let qimg = read_image(&bench.root.join(&q.image.path))?;
        for r in result.retrievals.iter().filter(|r| r.query_index == qi) {
            let yaw = r.yaw_deg.map_or("pooled".to_string(), |y| format!("yaw{y}"));
            let mut items = Vec::new();
            for (cam, idx, inl) in r.top.iter().take(strip_k) {
                let img = bench
                    .angles
                    .iter()
                    .flat_map(|a| a.references.iter())
                    .find(|i| &i.camera == cam && i.image_index == *idx)
                    .context("candidate image")?;
                items.push(ref_eval::viz::StripItem {
                    image: read_image(&bench.root.join(&img.path))?,
                    label: format!("{idx} {inl} INL"),
                    correct: idx.abs_diff(qi) <= cfg.index_tolerance,
                });
            }
            let strip = ref_eval::viz::retrieval_strip(&qimg, &format!("QUERY {qi} {yaw}"), &items, 4)?;
            write_atomic(&dir.join("strips").join(format!("query{qi:05}_{yaw}.png")), &strip)?;
            // Matches with the true reference and with the retrieved one.
            let angle = r.yaw_deg.and_then(|y| bench.angles.iter().find(|a| a.yaw_deg == y));
            let mut shown = vec![q.truth.true_reference];
            if let Some((_, top, _)) = r.top.first().map(|t| (t.0.clone(), t.1, t.2))
                && top != q.truth.true_reference
            {
                shown.push(top);
            }
            for idx in shown {
                let Some(img) = angle.and_then(|a| a.references.iter().find(|i| i.image_index == idx)) else {
                    continue;
                };
                let qf: Vec<_> = spec
                    .extractors
                    .iter()
                    .map(|e| cache.load_or_extract(*e, &bench.root, &q.image).map(|f| f.0))
                    .collect::<Result<_, _>>()?;
                let rf: Vec<_> = spec
                    .extractors
                    .iter()
                    .map(|e| cache.load_or_extract(*e, &bench.root, img).map(|f| f.0))
                    .collect::<Result<_, _>>()?;
                let parts: Vec<_> = qf.iter().zip(&rf).collect();
                let pr = ref_eval::score::score_pair(&parts, cfg, true)?;
                let inl = pr.verification.as_ref().map(|v| v.inliers.clone()).unwrap_or_default();
                let title = format!(
                    "{} QUERY {qi} VS {} {idx}: {} INLIERS OF {} MATCHES",
                    spec.name, img.camera, pr.inliers, pr.matches
                );
                let pic = ref_eval::viz::match_picture(
                    &qimg,
                    &read_image(&bench.root.join(&img.path))?,
                    &pr.correspondences,
                    &inl,
                    &title,
                    300,
                )?;
                write_atomic(&dir.join("matches").join(format!("query{qi:05}_{}_{idx:05}.png", img.camera)), &pic)?;
            }
        }
    }
    Ok(())
}

#[derive(Debug, Args)]
pub struct MatchArgs {
    #[command(flatten)]
    pub methods: MethodArgs,
    /// Query image.
    pub image_a: PathBuf,
    /// Reference image.
    pub image_b: PathBuf,
    /// Picture of the matches (PNG).
    #[arg(long)]
    pub out: PathBuf,
    /// A JSON file with the EvalConfig (matching, RANSAC, ensemble).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn match_pair(a: &MatchArgs) -> anyhow::Result<()> {
    let cfg: EvalConfig = super::extract::read_config(a.config.as_deref())?;
    cfg.validate()?;
    let methods = Methods::build(&a.methods)?;
    if methods.specs.len() != 1 {
        bail!("match takes one method (or one ensemble a+b)");
    }
    let spec = methods.spec(0);
    let (ia, ib) = (read_image(&a.image_a)?, read_image(&a.image_b)?);
    let fa: Vec<_> = spec.extractors.iter().map(|e| e.extract(&ia)).collect::<Result<_, _>>()?;
    let fb: Vec<_> = spec.extractors.iter().map(|e| e.extract(&ib)).collect::<Result<_, _>>()?;
    let parts: Vec<_> = fa.iter().zip(&fb).collect();
    let pr = ref_eval::score::score_pair(&parts, &cfg, true)?;
    let inl = pr.verification.as_ref().map(|v| v.inliers.clone()).unwrap_or_default();
    let title = format!("{}: {} INLIERS OF {} MATCHES", spec.name, pr.inliers, pr.matches);
    write_atomic(&a.out, &ref_eval::viz::match_picture(&ia, &ib, &pr.correspondences, &inl, &title, 300)?)?;
    let kp: Vec<String> = fa
        .iter()
        .zip(&fb)
        .zip(&spec.extractors)
        .map(|((x, y), e)| format!("{} {}/{} keypoints", e.method(), x.len(), y.len()))
        .collect();
    println!(
        "{}: {}; {} matches, {} RANSAC inliers; picture {}",
        spec.name,
        kp.join(", "),
        pr.matches,
        pr.inliers,
        a.out.display()
    );
    if let Some(v) = &pr.verification {
        println!("model (row-major): {:?}", v.model);
    }
    Ok(())
}

#[derive(Debug, Args)]
pub struct MmaArgs {
    #[command(flatten)]
    pub methods: MethodArgs,
    /// HPatches sequence folders (1.ppm .. 6.ppm and H_1_k).
    #[arg(long)]
    pub hpatches: Vec<PathBuf>,
    /// Or pairs from a rendered dataset (query with its true reference, depth ground truth).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Pairs taken from the dataset.
    #[arg(long, default_value_t = 5)]
    pub pairs: usize,
    /// Rotation step in degrees over 0-360.
    #[arg(long, default_value_t = 15.0)]
    pub step_deg: f64,
    /// Output folder [default: results/mma].
    #[arg(long, default_value = "results/mma")]
    pub out: PathBuf,
}

pub fn mma(a: &MmaArgs) -> anyhow::Result<()> {
    let mut pairs = Vec::new();
    for d in &a.hpatches {
        pairs.extend(ref_eval::mma::hpatches_pairs(d)?);
    }
    if let Some(ds) = &a.dataset {
        pairs.extend(ref_eval::mma::rendered_pairs(ds, a.pairs, 0.0)?);
    }
    if pairs.is_empty() {
        bail!("give --hpatches SEQUENCE... or --dataset DIR");
    }
    if !(a.step_deg > 0.0 && a.step_deg <= 360.0) {
        bail!("--step-deg must be in (0, 360]");
    }
    let cfg = ref_eval::mma::MmaConfig {
        angles_deg: (0..).map(|k| k as f64 * a.step_deg).take_while(|d| *d < 360.0).collect(),
        ..Default::default()
    };
    let methods = Methods::build(&a.methods)?;
    let progress = bar();
    for (name, parts) in &methods.specs {
        if parts.len() != 1 {
            bail!("mma takes single extractors, not the ensemble `{name}`");
        }
        let e = methods.extractors.get(&parts[0]).context("extractor")?;
        let r = ref_eval::mma::rotated_mma(e.as_ref(), &pairs, &cfg, &progress)?;
        let dir = a.out.join(name);
        write_atomic(&dir.join("mma.json"), serde_json::to_string_pretty(&r)?.as_bytes())?;
        let mut csv = String::from("angle_deg,matches,inliers");
        for t in &cfg.thresholds_px {
            csv.push_str(&format!(",mma_{t}px,mma_ransac_{t}px"));
        }
        csv.push('\n');
        for row in &r.rows {
            csv.push_str(&format!("{},{:.1},{:.1}", row.angle_deg, row.matches, row.inliers));
            for (m, mr) in row.mma.iter().zip(&row.mma_ransac) {
                csv.push_str(&format!(",{m:.4},{mr:.4}"));
            }
            csv.push('\n');
        }
        write_atomic(&dir.join("mma.csv"), csv.as_bytes())?;
        println!("{name}: MMA@3px by rotation (no RANSAC / RANSAC):");
        for row in &r.rows {
            println!(
                "  {:>5} deg  {:.3} / {:.3}  ({:.0} matches)",
                row.angle_deg,
                row.mma.get(2).copied().unwrap_or(0.0),
                row.mma_ransac.get(2).copied().unwrap_or(0.0),
                row.matches
            );
        }
        println!("written to {}", dir.display());
    }
    Ok(())
}
