//! `ref-dataset publish`, `ref-dataset verify` and `ref-dataset export`.

use crate::args::KindArg;
use crate::exit::usage;
use anyhow::Context as _;
use clap::{Args, Subcommand};
use ref_dataset_format::Dataset;
use ref_publish::archive::{verify_archive, write_archive};
use ref_publish::card::{SourceInfo, dataset_card};
use ref_publish::export::export_pairs;
use ref_publish::mcap::{McapOptions, verify_mcap, write_mcap};
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct PublishArgs {
    /// The dataset folder (written by `ref-dataset render`).
    #[arg(long, default_value = "datasets/default")]
    pub dataset: PathBuf,
    /// Outputs: `NAME.tar.zst` (archive) and/or `NAME.mcap` (Foxglove). Default: both, next
    /// to the dataset folder, named after it.
    #[arg(long)]
    pub out: Vec<PathBuf>,
    /// Licence of the source mesh, for the dataset card.
    #[arg(long)]
    pub licence: Option<String>,
    /// Attribution of the source mesh, for the dataset card.
    #[arg(long)]
    pub attribution: Option<String>,
    /// zstd level of the archive and the MCAP chunks.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(i32).range(1..=22))]
    pub zstd_level: i32,
    /// Leave depth images out of the MCAP.
    #[arg(long)]
    pub no_depth_in_mcap: bool,
    /// Evaluation results to include (the folder `ref-dataset eval` wrote; its `cache/` is left
    /// out). Default: `results/<dataset name>` when it exists, else the dataset's own
    /// `results/` folder, if any.
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Print what was written as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct VerifyArgs {
    /// A `.tar.zst` archive, an `.mcap` file or a dataset folder.
    pub path: PathBuf,
    /// Print the summary as JSON (a damaged input is still an error on stderr, exit 4).
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// A COLMAP text model of the poses: cameras.txt, images.txt, empty points3D.txt, and the
    /// rig (rigs.txt, frames.txt: one rig per trajectory, one frame per pose); with
    /// --database, a database.db with features, matches and verified geometries as well.
    Colmap(ColmapArgs),
    /// hloc-style pair lists (query, reference) for the evaluation protocol.
    Pairs(PairsArgs),
}

#[derive(Debug, Args)]
pub struct ColmapArgs {
    /// The dataset folder.
    #[arg(long, default_value = "datasets/default")]
    pub dataset: PathBuf,
    /// Trajectories to include (default all).
    #[arg(long = "traj")]
    pub trajs: Vec<String>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Leave out rigs.txt and frames.txt (a model for COLMAP before 3.12: every camera on its
    /// own).
    #[arg(long)]
    pub no_rig: bool,
    /// Also write `database.db`: the same cameras, rigs, frames and images, each image's
    /// keypoints (and u8 descriptors for SIFT), the mutual nearest-neighbour matches of each
    /// pair and their RANSAC-verified fundamental-matrix inliers (pairs: each camera's images
    /// up to --overlap poses apart, each query with its +-2 positives in every reference
    /// camera), ready for COLMAP's point_triangulator or pycolmap.triangulate_points.
    #[arg(long)]
    pub database: bool,
    /// Feature method of the database.
    #[arg(long, value_enum, default_value = "sift", requires = "database")]
    pub method: KindArg,
    /// Network weights for --method (ref and rord default to the shipped weights).
    #[arg(long, requires = "database")]
    pub weights: Option<PathBuf>,
    /// Keypoints per image in the database (eval's 2048 by default, so eval's feature cache
    /// is shared).
    #[arg(long, value_parser = crate::args::keypoints(), requires = "database")]
    pub top_k: Option<usize>,
    /// Within each trajectory, match each camera's images up to this many poses apart.
    #[arg(long, default_value_t = ref_publish::database::DEFAULT_OVERLAP, value_parser = clap::value_parser!(u32).range(1..=1000), requires = "database")]
    pub overlap: u32,
    /// Feature cache [default: results/<dataset>/cache, the one `eval` uses].
    #[arg(long, requires = "database")]
    pub cache: Option<PathBuf>,
    /// Threads for extraction and matching.
    #[arg(long, value_parser = crate::args::threads(), requires = "database")]
    pub jobs: Option<usize>,
    /// Print the files written as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct PairsArgs {
    /// The dataset folder.
    #[arg(long, default_value = "datasets/default")]
    pub dataset: PathBuf,
    /// Only each query's ground-truth positives (+-2 indices), not every reference.
    #[arg(long)]
    pub positives_only: bool,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the files written as JSON.
    #[arg(long)]
    pub json: bool,
}

fn open_verified(dir: &Path) -> anyhow::Result<Dataset> {
    let ds = Dataset::open(dir).with_context(|| format!("opening the dataset {}", dir.display()))?;
    ds.verify().context("the dataset cannot be published as it is")?;
    Ok(ds)
}

/// The results folder to publish: `--results`, else `results/<dataset name>` if present, else
/// the dataset's own `results/` if present.
fn results_dir(args: &PublishArgs, ds: &Dataset) -> Option<PathBuf> {
    if let Some(r) = &args.results {
        return Some(r.clone());
    }
    let beside = Path::new("results").join(&ds.name);
    let own = args.dataset.join("results");
    [beside, own].into_iter().find(|p| p.is_dir())
}

/// Result tables written by `ref-dataset eval` (`<results>/<method>/recall.md`), when present.
fn results_sections(results: Option<&Path>) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let Some(Ok(entries)) = results.map(std::fs::read_dir) else { return out };
    let mut dirs: Vec<PathBuf> = entries.flatten().map(|e| e.path()).filter(|p| p.is_dir()).collect();
    dirs.sort();
    for d in dirs {
        if let Ok(table) = ref_files::read_text(&d.join("recall.md"), ref_files::MAX_TEXT_FILE_BYTES) {
            let method = d.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            out.push((format!("Results: {method}"), table));
        }
    }
    out
}

pub fn publish(args: &PublishArgs) -> anyhow::Result<()> {
    let ds = open_verified(&args.dataset)?;
    // The dataset may not change while it is packed.
    let _lock = crate::args::lock(&args.dataset, None, "ref-dataset publish")?;
    let source = SourceInfo { licence: args.licence.clone(), attribution: args.attribution.clone() };
    let results = results_dir(args, &ds);
    if let Some(r) = &results
        && !r.is_dir()
    {
        anyhow::bail!("{}: the results folder does not exist", r.display());
    }
    let card = dataset_card(&ds, &source, &results_sections(results.as_deref()));
    let outs = if args.out.is_empty() {
        let parent = args.dataset.parent().unwrap_or(Path::new("."));
        vec![parent.join(format!("{}.tar.zst", ds.name)), parent.join(format!("{}.mcap", ds.name))]
    } else {
        args.out.clone()
    };
    for out in &outs {
        crate::args::sweep_beside(out);
    }
    let mut written = Vec::new();
    for out in &outs {
        let name = out.display().to_string();
        if name.ends_with(".tar.zst") {
            let r = write_archive(&ds, &card, results.as_deref(), out, args.zstd_level)
                .with_context(|| format!("writing {name}"))?;
            if !args.json {
                println!(
                    "wrote {name}: {} files, {:.1} MB of content, {:.1} MB compressed",
                    r.files,
                    r.content_bytes as f64 / 1e6,
                    r.bytes as f64 / 1e6
                );
            }
            written.push(serde_json::json!({ "kind": "archive", "report": r }));
        } else if name.ends_with(".mcap") {
            let options = McapOptions {
                zstd_level: args.zstd_level,
                include_depth: !args.no_depth_in_mcap,
                ..McapOptions::default()
            };
            let r = write_mcap(&ds, &card, out, &options).with_context(|| format!("writing {name}"))?;
            if !args.json {
                println!(
                    "wrote {name}: {} messages on {} channels, {} attachments, {:.1} MB",
                    r.messages,
                    r.channels,
                    r.attachments,
                    r.bytes as f64 / 1e6
                );
            }
            written.push(serde_json::json!({ "kind": "mcap", "report": r }));
        } else {
            usage!("--out {name}: give a name ending in .tar.zst (archive) or .mcap (Foxglove)");
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&written)?);
    }
    Ok(())
}

pub fn verify(args: &VerifyArgs) -> anyhow::Result<()> {
    let name = args.path.display().to_string();
    let (kind, summary, text) = if name.ends_with(".tar.zst") {
        let s = verify_archive(&args.path)?;
        let text = format!(
            "{name}: OK, {} files ({:.1} MB) match SHA256SUMS and manifest.json",
            s.files,
            s.bytes as f64 / 1e6
        );
        ("archive", serde_json::to_value(&s)?, text)
    } else if name.ends_with(".mcap") {
        let s = verify_mcap(&args.path)?;
        let text =
            format!("{name}: OK, {} messages on {} channels, {} attachments", s.messages, s.channels, s.attachments);
        ("mcap", serde_json::to_value(&s)?, text)
    } else if args.path.is_dir() {
        let ds = Dataset::open(&args.path)?;
        ds.verify()?;
        let files = ds.manifest.files.len();
        ("dataset", serde_json::json!({ "files": files }), format!("{name}: OK, {files} files match manifest.json"))
    } else {
        usage!("{name}: give a .tar.zst archive, an .mcap file or a dataset folder");
    };
    if args.json {
        let report = serde_json::json!({ "path": args.path, "kind": kind, "ok": true, "summary": summary });
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{text}");
    }
    Ok(())
}

/// `export colmap --database`: features of every image of the model (through the feature
/// cache), matches and verification of every pair, then the database file.
fn colmap_database(
    a: &ColmapArgs,
    ds: &Dataset,
    model: &ref_publish::export::ColmapModel,
) -> anyhow::Result<ref_publish::database::DatabaseReport> {
    use ref_publish::database;
    let extractor = crate::args::ExtractorArgs {
        method: a.method,
        weights: a.weights.clone(),
        top_k: a.top_k,
        single_scale: false,
        unpooled: false,
        config: None,
        precision: crate::args::PrecisionArg::Fp32,
    }
    .eval_config()?
    .build()?;
    let cache_dir = a.cache.clone().unwrap_or_else(|| Path::new("results").join(&ds.name).join("cache"));
    crate::args::sweep(&cache_dir, true);
    let cache = ref_eval::cache::FeatureCache::new(cache_dir);
    let images: Vec<ref_eval::protocol::Image> = model
        .images
        .iter()
        .map(|i| {
            Ok(ref_eval::protocol::Image {
                image_index: i.image_index,
                camera: String::new(),
                path: i.name.clone(),
                sha256: ds.sha256(&i.name)?.to_owned(),
                camera_in_world: i.cam_from_world.inverse().translation,
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let jobs = a.jobs.unwrap_or_else(rayon::current_num_threads);
    let bar = crate::progress::Bar::new("{msg:>12} [{bar:30}] {pos}/{len}  {rate}  ETA {eta_precise}");
    let refs: Vec<&ref_eval::protocol::Image> = images.iter().collect();
    cache.ensure(extractor.as_ref(), &ds.root, &refs, jobs, &bar)?;
    let mut features = std::collections::BTreeMap::new();
    for (m, i) in model.images.iter().zip(&images) {
        let f = cache.get(extractor.as_ref(), &i.sha256)?.with_context(|| format!("{}: no features", i.path))?;
        features.insert(m.id, f);
    }
    let settings = database::DatabaseSettings {
        overlap: a.overlap,
        descriptors: a.method == KindArg::Sift,
        ..database::DatabaseSettings::default()
    };
    let pairs = database::database_pairs(ds, model, settings.overlap);
    let bar = crate::progress::Bar::new("{msg:>12} [{bar:30}] {pos}/{len} pairs  {rate}  ETA {eta_precise}");
    bar.begin(pairs.len() as u64, &format!("match {}", extractor.method()));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    let geometries = pool.install(|| database::match_pairs(&pairs, &features, &settings, &|| bar.0.inc(1)))?;
    bar.0.finish_and_clear();
    let stored = database::database_images(&features, settings.descriptors)?;
    Ok(database::write_database(&a.out.join("database.db"), model, &stored, &geometries)?)
}

pub fn export(command: &ExportCommand) -> anyhow::Result<()> {
    let (mut files, json, database) = match command {
        ExportCommand::Colmap(a) => {
            let ds = open_verified(&a.dataset)?;
            let model = ref_publish::export::colmap_model(&ds, &a.trajs, !a.no_rig)?;
            let files = ref_publish::export::write_colmap_text(&model, !a.no_rig, &a.out)?;
            let database = if a.database { Some(colmap_database(a, &ds, &model)?) } else { None };
            (files, a.json, database)
        }
        ExportCommand::Pairs(a) => (export_pairs(&open_verified(&a.dataset)?, a.positives_only, &a.out)?, a.json, None),
    };
    if let Some(d) = &database {
        files.push(d.path.clone());
    }
    if json {
        let report = match &database {
            Some(d) => serde_json::json!({ "files": files, "database": d }),
            None => serde_json::json!({ "files": files }),
        };
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        for f in &files {
            println!("wrote {}", f.display());
        }
        if let Some(d) = &database {
            println!(
                "database: {} images, {} keypoints; {} pairs, {} matches; {} pairs verified with {} inliers",
                d.images, d.keypoints, d.pairs, d.matches, d.verified_pairs, d.inliers
            );
        }
    }
    Ok(())
}
