//! `ref-dataset render`: renders a trajectory with a rig into a dataset folder.
//!
//! `--traj brown --cams 8` flies the reference trajectory with the paper's 8-yaw rig;
//! `--traj yellow --cams 1` the queries with one nadir camera. When both trajectories of a
//! query/reference pair are complete, the query's ground truth is (re)computed.

use crate::exit::usage;
use anyhow::Context as _;
use clap::Args;
use ref_capture::dataset::{RenderJob, Shard, load_manifests, render_trajectory};
use ref_capture::flights::Flights;
use ref_capture::scene::DEFAULT_SCENE;
use ref_capture::truth::{OverlapConfig, write_ground_truth};
use ref_conditions::Flight;
use ref_raster::RasterConfig;

/// The conditions the README's main job renders under.
pub const DEFAULT_CONDITIONS: &str = "revisit";
use ref_rig::Rig;
use std::path::PathBuf;

use crate::args::{AaArg, DepthArg, ImportArgs, lock, parse_size, prepare_scene};
use crate::progress::Bar;

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Scene file (.gltf, .glb, .obj), or `city` / `city:SEED`.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// Trajectory: `brown`, `yellow` or the path of a trajectory file.
    #[arg(long)]
    pub traj: String,
    /// Cameras: 1 = the nadir query camera, 2..8 = the first N of the paper's reference rig
    /// (yaws 0, 15, 30, 45, 60, 75, 90, 180); with --rig, the first N of its cameras.
    /// Default: 8 for a reference trajectory, 1 for a query trajectory.
    #[arg(long)]
    pub cams: Option<usize>,
    /// Rig file (JSON or TOML): camera model and yaw/pitch/roll per camera.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Dataset folder.
    #[arg(long, default_value = "datasets/default")]
    pub out: PathBuf,
    /// Image size WIDTHxHEIGHT (keeps the rig's horizontal field of view).
    #[arg(long)]
    pub size: Option<String>,
    /// Render only the first N poses.
    #[arg(long)]
    pub limit: Option<u32>,
    /// Render only shard I of N (poses with index % N == I), e.g. 0/4; `auto` (or `auto/N`)
    /// takes it from a Slurm array task or a Kubernetes Indexed Job. A run without --shard
    /// afterwards merges the shards (verifying their images, not rendering them again).
    #[arg(long)]
    pub shard: Option<String>,
    /// Depth storage.
    #[arg(long, value_enum, default_value = "png16")]
    pub depth: DepthArg,
    /// Samples per pixel (1, 2, 4, 8, 16).
    #[arg(long, default_value_t = RasterConfig::default().samples)]
    pub samples: u32,
    /// Anti-aliasing mode.
    #[arg(long, value_enum, default_value = "msaa")]
    pub aa: AaArg,
    /// Flight conditions: a preset (`ref-dataset conditions list`) or a .toml/.json file;
    /// a preset's reference part is used for a reference trajectory, its query part for a
    /// query trajectory.
    #[arg(long, default_value = DEFAULT_CONDITIONS)]
    pub conditions: String,
    /// Replace a dataset in --out made with another configuration.
    #[arg(long)]
    pub force: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub import: ImportArgs,
}

fn rig_for(args: &RenderArgs, is_query: bool) -> anyhow::Result<Rig> {
    let mut rig = match &args.rig {
        Some(path) => Rig::load(path)?,
        None if args.cams.unwrap_or(if is_query { 1 } else { 8 }) == 1 => Rig::query(),
        None => Rig::reference(),
    };
    let cams = args.cams.unwrap_or(if args.rig.is_some() || !is_query { rig.cameras.len() } else { 1 });
    if cams == 0 || cams > rig.cameras.len() {
        usage!(
            "--cams {cams}: the {} has {} cameras",
            args.rig.as_ref().map_or("paper's reference rig".to_owned(), |p| format!("rig {}", p.display())),
            rig.cameras.len()
        );
    }
    rig.cameras.truncate(cams);
    if let Some(size) = &args.size {
        let (w, h) = parse_size("--size", size)?;
        rig.model.width = w;
        rig.model.height = h;
        // A loaded rig was checked as a file; what fails now is the --size given.
        rig.validate().map_err(crate::exit::as_usage)?;
    }
    rig.validate()?;
    Ok(rig)
}

pub fn run(args: &RenderArgs) -> anyhow::Result<()> {
    let shard = match &args.shard {
        Some(s) => Some(Shard::resolve(s)?),
        None => None,
    };
    if args.limit == Some(0) {
        usage!("--limit must be at least 1");
    }
    let raster = RasterConfig { samples: args.samples, antialiasing: args.aa.into(), ..RasterConfig::default() };
    raster.validate().map_err(crate::exit::as_usage)?;
    // Conditions files are checked before anything is loaded or written.
    let conditions_file = ref_conditions::ConditionsFile::from_arg(&args.conditions)?;
    let scene = prepare_scene(&args.scene, &args.import)?;
    let flights = Flights::new(&scene);
    let (trajectory, source) = flights.resolve(&args.traj)?;
    let reference = flights.reference_of(&trajectory, &source)?;
    let flight = if trajectory.index_from.is_some() { Flight::Query } else { Flight::Reference };
    let mut conditions = conditions_file.for_flight(flight);
    let procedural = matches!(scene.spec, ref_capture::scene::SceneSpec::City { .. });
    if !procedural && conditions.scene_changes.parked_cars.take().is_some() {
        // Recorded as applied: a scene file has no parked cars to change.
        eprintln!(
            "warning: conditions '{}': parked-car changes apply to the procedural city only; not applied to {}",
            conditions.name,
            scene.spec.label()
        );
    }
    let rig = rig_for(args, trajectory.index_from.is_some())?;
    // Shards of the reference and the query flights may run at once: each locks its own part.
    let part = shard.map(|s| format!("{}.{}", trajectory.name, s.tag()));
    let _lock = lock(&args.out, part.as_deref(), &format!("ref-dataset render --traj {}", args.traj))?;
    let changed = scene.changed_for(&conditions)?;
    let job = RenderJob {
        out_dir: args.out.clone(),
        scene: changed.as_ref().unwrap_or(&scene.raster),
        scene_record: scene.record.clone(),
        surface: &scene.surface,
        trajectory,
        reference,
        rig,
        raster,
        conditions,
        procedural,
        depth: args.depth.into(),
        limit: args.limit,
        shard,
        force: args.force,
        batch_poses: 2,
    };
    let bar = Bar::new("{msg:>8} [{bar:30}] {pos}/{len} images  {rate}  elapsed {elapsed_precise}  ETA {eta_precise}");
    let report = render_trajectory(&job, &bar).with_context(|| format!("rendering into {}", args.out.display()))?;

    // Ground truth for every query whose reference is complete (not in sharded runs: the
    // unsharded merge run does it).
    let mut truths = Vec::new();
    if shard.is_none()
        && let Some(manifest) = load_manifests(&args.out)?
    {
        for (name, rec) in &manifest.trajectories {
            let Some(reference) = &rec.trajectory.index_from else { continue };
            let involved = name == &report.trajectory || reference == &report.trajectory;
            let complete = rec.complete && manifest.trajectories.get(reference).is_some_and(|r| r.complete);
            if involved && complete {
                truths.push(
                    write_ground_truth(&args.out, name, &scene.surface, &OverlapConfig::default())
                        .with_context(|| format!("ground truth of '{name}'"))?,
                );
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let per_s = if report.render_s > 0.0 { report.images_rendered as f64 / report.render_s } else { 0.0 };
        println!(
            "{}: {} images rendered, {} verified and kept, of {} wanted ({} poses); {:.1} s, {}{}",
            report.trajectory,
            report.images_rendered,
            report.images_verified,
            report.images_wanted,
            report.poses,
            report.render_s,
            crate::progress::rate(per_s).replace("/s", " images/s"),
            if report.complete { "; complete" } else { "; incomplete (run again to continue)" }
        );
        if let Some(c) = &report.tile_cache {
            println!(
                "tiles streamed: {} loads, {} cache hits, {} evictions, cache peak {:.0} MiB, {:.1} s loading",
                c.loads,
                c.hits,
                c.evictions,
                c.peak_cached_bytes as f64 / f64::from(1u32 << 20),
                c.load_s
            );
        }
        println!("manifest {}", report.manifest.display());
        for t in &truths {
            println!("ground truth {}", t.display());
        }
    }
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}
