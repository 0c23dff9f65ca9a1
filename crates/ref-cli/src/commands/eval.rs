//! `ref-dataset eval`: the benchmark. `ref-dataset match`: one pair. `ref-dataset mma`: the
//! rotated-pair matching-accuracy study.
//!
//! `eval --method ensemble` evaluates ReF + RoRD pooled as RoRD does; `--method a,b,c`
//! evaluates several and plots them together. Results go to `results/<dataset>/<method>/`
//! (`recall.json`, `recall.csv`, `recall.md`, `run.json`, `matches/`, `strips/`), the plot to
//! `results/<dataset>/recall_vs_angle.png` (every method found there); features are cached in
//! `results/<dataset>/cache/` keyed by image and extractor.
//!
//! On a cluster: `eval --shard I/N` (or `auto` in a Slurm array or Kubernetes Indexed Job)
//! scores the queries at positions `k % N == I` and writes `<out>/<method>/shards/part.IofN.json`;
//! `eval --merge` then writes the tables and the plot, byte-identical to an unsharded run, or
//! names the shards that are missing, stale or duplicated.
//!
//! Any method, through hloc's exchange files: `eval --features features.h5` scores stored
//! features (hloc's layout, image names relative to the dataset root; or a folder of our
//! feature files as `extract --dataset D --out DIR` writes) with our MNN and RANSAC as the
//! method `external(features.h5)` (results in `<out>/external-features/`); `--matches
//! matches.h5` adds stored matches, verified by our RANSAC instead of MNN. Every image and
//! pair is looked up before scoring starts. See docs/your-method.md.

use crate::exit::usage;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::Args;
use ref_dataset_format::write_atomic;
use ref_eval::cache::{FeatureCache, read_image};
use ref_eval::protocol::Benchmark;
use ref_eval::source::{FeatureFolder, FeatureStore, HlocFeatures, HlocMatches, MatchStore};
use ref_eval::{EvalConfig, MethodSpec, Protocol};

use crate::args::{MethodArgs, read_config};
use crate::progress::Bar;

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
    #[arg(long, value_delimiter = ',', value_parser = yaw_deg)]
    pub angles: Option<Vec<f64>>,
    /// per-angle (the paper's) or pooled (every camera in one candidate set).
    #[arg(long, value_enum, default_value = "per-angle")]
    pub protocol: ProtocolArg,
    /// Evaluate only the first N queries.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub max_queries: Option<usize>,
    /// The geometric verifier: lo-ransac (ours: forward reprojection error, as OpenCV) or
    /// pydegensac (pydegensac 0.3.0's homography RANSAC, as RoRD's evaluation ran it: Sampson
    /// error, symmetric check, MSAC) [default: the --config file's, else lo-ransac]. A method
    /// file's own `[verification]` wins.
    #[arg(long, value_enum)]
    pub verifier: Option<VerifierArg>,
    /// Queries (image_index) to draw match pictures and retrieval strips for (with --shard:
    /// drawn by --merge).
    #[arg(long, value_delimiter = ',', default_value = "")]
    pub viz: Vec<String>,
    /// Candidates in each retrieval strip.
    #[arg(long, default_value_t = 5, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=100))]
    pub strip_k: usize,
    /// A JSON file with the full EvalConfig (matching, RANSAC, ensemble, ...); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Skip checking every dataset file against its manifest (sizes and sha256) before scoring.
    #[arg(long)]
    pub no_verify: bool,
    /// Score only shard I of N of the queries (positions k % N == I), e.g. 0/2, into
    /// `<out>/<method>/shards/`; `auto` (or `auto/N`) takes it from a Slurm array task or a
    /// Kubernetes Indexed Job. `--merge` then writes the results.
    #[arg(long, conflicts_with = "merge")]
    pub shard: Option<String>,
    /// Merge the shards written by `--shard` runs into the results of a whole run (the same
    /// bytes), after checking that every shard is there, once, with these settings.
    #[arg(long)]
    pub merge: bool,
    /// Print a JSON summary (each method's rows, folder and timings) instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Stored features to evaluate instead of --method: an hloc `features.h5` (one group per
    /// image named by its path relative to the dataset root, e.g. `brown/cam3_yaw45/00005.png`,
    /// with `keypoints` N x 2, `descriptors` D x N, `scores`) or a folder of our feature files
    /// (`extract --dataset D --out DIR`). Scored with MNN and RANSAC as `external(<file>)`,
    /// used as stored (no --top-k).
    #[arg(long)]
    pub features: Option<PathBuf>,
    /// Stored matches of every query-reference pair (an hloc `matches.h5`, `matches0` per
    /// pair, hloc's current or old pair names, either order) for --features' keypoints:
    /// verified with RANSAC instead of MNN.
    #[arg(long, requires = "features")]
    pub matches: Option<PathBuf>,
}

/// A method of stored features (and matches) opened from --features / --matches.
struct Stored {
    features: Box<dyn FeatureStore>,
    matches: Option<Box<dyn MatchStore>>,
    /// The results folder: `external-<stem>` of the matches file, else of the features.
    folder: String,
    /// `external(features.h5)` or `external(features.h5+matches.h5)`.
    label: String,
}

fn file_label(p: &Path) -> String {
    p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// `external-<stem>`, with anything but letters, digits, `-`, `_` and `.` made `-`.
fn folder_of(p: &Path) -> String {
    let stem = if p.is_dir() { p.file_name() } else { p.file_stem() };
    let stem = stem.map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "features".into());
    let clean: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '-' }).collect();
    format!("external-{clean}")
}

fn is_h5(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("h5") || e.eq_ignore_ascii_case("hdf5"))
}

fn open_stored(a: &EvalArgs) -> anyhow::Result<Option<Stored>> {
    let Some(fp) = &a.features else { return Ok(None) };
    let features: Box<dyn FeatureStore> = if fp.is_dir() {
        Box::new(FeatureFolder::open(fp).with_context(|| format!("--features {}", fp.display()))?)
    } else if is_h5(fp) {
        crate::args::hdf5_readable(fp).with_context(|| format!("--features {}", fp.display()))?;
        Box::new(HlocFeatures::open(fp).with_context(|| format!("--features {}", fp.display()))?)
    } else {
        usage!("--features {}: give an hloc features file (.h5) or a folder of feature files", fp.display());
    };
    let matches: Option<Box<dyn MatchStore>> = match &a.matches {
        Some(mp) if is_h5(mp) => {
            crate::args::hdf5_readable(mp).with_context(|| format!("--matches {}", mp.display()))?;
            Some(Box::new(HlocMatches::open(mp).with_context(|| format!("--matches {}", mp.display()))?))
        }
        Some(mp) => usage!("--matches {}: give an hloc matches file (.h5)", mp.display()),
        None => None,
    };
    let label = match &a.matches {
        Some(mp) => format!("external({}+{})", file_label(fp), file_label(mp)),
        None => format!("external({})", file_label(fp)),
    };
    let folder = folder_of(a.matches.as_deref().unwrap_or(fp));
    Ok(Some(Stored { features, matches, folder, label }))
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProtocolArg {
    PerAngle,
    Pooled,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum VerifierArg {
    LoRansac,
    Pydegensac,
}

fn bar() -> Bar {
    Bar::new("{msg:>14} [{bar:30}] {pos}/{len}  {rate}  ETA {eta_precise}")
}

fn dataset_name(p: &Path) -> String {
    p.canonicalize()
        .ok()
        .and_then(|c| c.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "dataset".into())
}

/// The recall figure's title (the scene) and subtitle (the dataset, both flights' conditions,
/// the queries per angle), so a figure says what it measured without its folder.
fn figure_titles(ds: &ref_dataset_format::Dataset, bench: &Benchmark) -> (String, String) {
    let source = &ds.manifest.scene.source;
    let scene = Path::new(source).file_name().map_or(source.clone(), |n| n.to_string_lossy().into_owned());
    let conditions = |t: &str| ds.manifest.trajectories.get(t).map_or("?".to_owned(), |r| r.conditions.name.clone());
    let (q, r) = (&bench.query_trajectory, &bench.reference_trajectory);
    let per_angle = bench.queries.len();
    (
        format!("Recall@1 on {scene}"),
        format!(
            "dataset {}: query {q} under `{}`, reference {r} under `{}` conditions; {per_angle} queries per angle",
            ds.name,
            conditions(q),
            conditions(r)
        ),
    )
}

pub fn run(a: &EvalArgs) -> anyhow::Result<()> {
    let mut cfg: EvalConfig = read_config(a.config.as_deref())?;
    // The file's settings are an input; what the flags change is the command line's.
    cfg.validate()?;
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
    if let Some(v) = a.verifier {
        cfg.ransac.verifier = match v {
            VerifierArg::LoRansac => ref_eval::Verifier::LoRansac,
            VerifierArg::Pydegensac => ref_eval::Verifier::Pydegensac,
        };
    }
    cfg.validate().map_err(crate::exit::as_usage)?;
    let shard = a.shard.as_deref().map(ref_dataset_format::Shard::resolve).transpose()?;
    let cannot = || format!("{}: cannot evaluate", a.dataset.display());
    let ds = ref_dataset_format::Dataset::open(&a.dataset).with_context(cannot)?;
    if !a.no_verify {
        ds.verify().context("the dataset does not match its manifest (pass --no-verify to evaluate it as it is)")?;
    }
    let bench = Benchmark::from_dataset(&ds, &cfg).with_context(cannot)?;
    let viz: Vec<u32> = a
        .viz
        .iter()
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<u32>().with_context(|| format!("--viz: `{s}` is not an image_index")))
        .collect::<anyhow::Result<_>>()?;
    if let Some(qi) = viz.iter().find(|&&qi| !bench.queries.iter().any(|q| q.image.image_index == qi)) {
        usage!("--viz: no query with image_index {qi}");
    }
    let stored = open_stored(a)?;
    let methods = if stored.is_some() { None } else { Some(a.methods.build()?) };
    let specs: Vec<(MethodSpec<'_>, EvalConfig)> = match (&stored, &methods) {
        (Some(s), _) => vec![(
            MethodSpec::stored(&s.folder, &s.label, s.features.as_ref(), s.matches.as_deref(), &cfg),
            cfg.clone(),
        )],
        (None, Some(m)) => (0..m.methods.len()).map(|k| m.spec(k, &cfg)).collect(),
        (None, None) => Vec::new(),
    };
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("results").join(dataset_name(&a.dataset)));
    let part = shard.map(|s| format!("eval.{}", s.tag()));
    let _lock = crate::args::lock(&out, part.as_deref(), "ref-dataset eval")?;
    let cache_dir = a.cache.clone().unwrap_or_else(|| out.join("cache"));
    crate::args::sweep(&cache_dir, true);
    let cache = FeatureCache::new(cache_dir);
    let jobs = a.methods.jobs.unwrap_or_else(rayon::current_num_threads);
    let progress = bar();
    let mut summary = Vec::new();
    for (spec, method_cfg) in &specs {
        let (spec, method_cfg) = (spec, method_cfg.clone());
        let dir = out.join(&spec.name);
        if let Some(shard) = shard {
            let (path, part) =
                ref_eval::shard::evaluate_shard(&bench, spec, &cache, &method_cfg, jobs, &progress, shard, &dir)?;
            if a.json {
                summary.push(serde_json::json!({
                    "method": part.method,
                    "shard": shard,
                    "queries": part.queries,
                    "part": path,
                    "pairs_scored": part.pairs_scored,
                    "extract_s": part.run.extract_s,
                    "score_s": part.run.score_s,
                }));
            } else {
                println!(
                    "{}: shard {shard}: {} of {} queries, {} pairs scored (extraction {:.1} s, matching {:.1} s); part \
                     written to {}",
                    part.method,
                    part.queries.len(),
                    part.benchmark_queries,
                    part.pairs_scored,
                    part.run.extract_s,
                    part.run.score_s,
                    path.display()
                );
            }
            continue;
        }
        let (result, info) = if a.merge {
            ref_eval::shard::merge(&bench, spec, &method_cfg, &dir)?
        } else {
            ref_eval::evaluate(&bench, spec, &cache, &method_cfg, jobs, &progress)?
        };
        ref_eval::report::write_results(&dir, &result, &info)?;
        ref_eval::viz::draw_queries(&bench, spec, &cache, &method_cfg, &result, &dir, &viz, a.strip_k)?;
        if a.json {
            summary.push(serde_json::json!({
                "method": result.method,
                "results": dir,
                "rows": result.rows,
                "pairs_scored": result.pairs_scored,
                "extract_s": info.extract_s,
                "score_s": info.score_s,
                "pairs_per_s": info.pairs_per_s,
            }));
            continue;
        }
        print!("{}", ref_eval::report::markdown(&result));
        println!(
            "written to {} (extraction {:.1} s, matching {:.1} s, {})\n",
            dir.display(),
            info.extract_s,
            info.score_s,
            crate::progress::rate(info.pairs_per_s).replace("/s", " pairs/s")
        );
    }
    if shard.is_some() {
        if a.json {
            println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "shards": summary }))?);
        } else {
            println!("merge the shards with: ref-dataset eval --merge (and the same settings)");
        }
        return Ok(());
    }
    let (title, subtitle) = figure_titles(&ds, &bench);
    let plot = ref_eval::report::plot_all(&out, &title, &subtitle)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "methods": summary, "plot": plot }))?);
    } else if !plot.is_empty() {
        let names: Vec<String> = plot.iter().map(|p| p.display().to_string()).collect();
        println!("plot: {}", names.join(", "));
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
    /// Picture of the matches: `.svg` (vector lines and text over the embedded images), `.pdf`
    /// or `.png`.
    #[arg(long)]
    pub out: PathBuf,
    /// A JSON file with the EvalConfig (matching, RANSAC, ensemble).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The reference camera's yaw relative to the query, degrees: the rotation a
    /// rotation-prior method (`ref-rotation-prior`) shifts the query's channels by.
    #[arg(long, value_parser = yaw_deg)]
    pub yaw_deg: Option<f64>,
}

pub fn match_pair(a: &MatchArgs) -> anyhow::Result<()> {
    let extension = a.out.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if !["svg", "pdf", "png"].contains(&extension.as_str()) {
        usage!("--out {}: give a name ending in .svg, .pdf or .png", a.out.display());
    }
    let cfg: EvalConfig = read_config(a.config.as_deref())?;
    cfg.validate()?;
    let methods = a.methods.build()?;
    if methods.methods.len() != 1 {
        usage!("match takes one method (or one ensemble a+b)");
    }
    let (spec, cfg) = methods.spec(0, &cfg);
    let (ia, ib) = (read_image(&a.image_a)?, read_image(&a.image_b)?);
    if spec.rotation_prior.is_some() && a.yaw_deg.is_none() {
        usage!("method {} matches with a rotation prior: give the reference's relative yaw with --yaw-deg", spec.name);
    }
    if spec.rotation_prior.is_none() && a.yaw_deg.is_some() {
        usage!("--yaw-deg applies to a rotation-prior method (ref-rotation-prior), not {}", spec.name);
    }
    let fa: Vec<_> = spec.extractors.iter().map(|e| e.extract(&ia)).collect::<Result<_, _>>()?;
    let fb: Vec<_> = spec.extractors.iter().map(|e| e.extract(&ib)).collect::<Result<_, _>>()?;
    let shifted = spec.query_features(&fa, a.yaw_deg)?;
    let parts: Vec<_> = shifted.iter().zip(&fb).collect();
    let pr = ref_eval::score::score_pair(&parts, &cfg, true)?;
    let inl = pr.verification.as_ref().map(|v| v.inliers.clone()).unwrap_or_default();
    let title = format!("{}: {} inliers of {} matches", spec.name, pr.inliers, pr.matches);
    let figure = ref_eval::viz::match_picture(&ia, &ib, &pr.correspondences, &inl, &title, 300)?;
    let bytes = figure.file(&extension, 1.0)?.with_context(|| format!("--out {}", a.out.display()))?;
    write_atomic(&a.out, &bytes)?;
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
        usage!("give --hpatches SEQUENCE... or --dataset DIR");
    }
    if !(a.step_deg > 0.0 && a.step_deg <= 360.0) {
        usage!("--step-deg must be in (0, 360]");
    }
    let cfg = ref_eval::mma::MmaConfig {
        angles_deg: (0..).map(|k| k as f64 * a.step_deg).take_while(|d| *d < 360.0).collect(),
        ..Default::default()
    };
    let methods = a.methods.build()?;
    let progress = bar();
    for m in &methods.methods {
        let (name, parts) = (&m.folder, &m.extractors);
        if parts.len() != 1 {
            usage!("mma takes single extractors, not the ensemble `{}`", m.label);
        }
        if m.config.rotation_prior {
            usage!(
                "mma scores extractors on their own; `{}` is a matching rule (try --method ref --unpooled)",
                m.label
            );
        }
        let e = &methods.extractors[parts[0]].1;
        let r = ref_eval::mma::rotated_mma(e.as_ref(), &pairs, &cfg, &progress)?;
        let dir = a.out.join(name);
        ref_eval::mma::write_results(&dir, &r)?;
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

/// One `--angles` value: a finite yaw in degrees, [-360, 360].
fn yaw_deg(s: &str) -> Result<f64, String> {
    crate::args::number_in(s, -360.0, 360.0, false)
}
