//! `ref-dataset traj plan` and `ref-dataset traj show`.

use crate::exit::usage;
use anyhow::Context as _;
use clap::{Args, Subcommand};
use ref_capture::dataset::{image_indices, sample_checked};
use ref_capture::map::{MapConfig, MapTrack};
use ref_capture::plan::{PlanConfig, Prefer, plan};
use std::path::PathBuf;

use ref_capture::flights::Flights;
use ref_capture::scene::DEFAULT_SCENE;
use ref_dataset_format::write_atomic;

use crate::args::{ImportArgs, prepare_scene};

#[derive(Debug, Subcommand)]
pub enum TrajCommand {
    /// Plan the reference (brown) and query (yellow) trajectories for a scene.
    Plan(PlanArgs),
    /// Draw a top-down map of the scene with trajectories and their image indices.
    Show(ShowArgs),
}

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Scene file (.gltf, .glb, .obj), or `city` / `city:SEED`.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// Folder for `<brown>.json` and `<yellow>.json`.
    #[arg(long, default_value = "trajectories")]
    pub out_dir: PathBuf,
    /// Flight height above the ground, metres (lowered for small scenes).
    #[arg(long, default_value_t = PlanConfig::default().altitude_m)]
    pub altitude_m: f64,
    /// Poses on the reference trajectory.
    #[arg(long, default_value_t = PlanConfig::default().reference_positions)]
    pub reference_positions: u32,
    /// Poses on the query trajectory.
    #[arg(long, default_value_t = PlanConfig::default().query_positions)]
    pub query_positions: u32,
    /// A planning preset: `paper` (the paper's 200 references and 20 queries, the defaults) or
    /// `benchmark` (500 references and 100 queries per angle, for tighter intervals: 20
    /// queries give Recall@1 intervals about 40 points wide, 100 about 18; queries must be 5
    /// reference poses apart, hence the denser reference). Sets --reference-positions and
    /// --query-positions where they are not given.
    #[arg(long, value_parser = ["paper", "benchmark"])]
    pub preset: Option<String>,
    /// Sideways offset of the queries from the reference path, metres.
    #[arg(long, default_value_t = PlanConfig::default().query_offset_m)]
    pub query_offset_m: f64,
    /// Heading offset of the queries, degrees.
    #[arg(long, default_value_t = PlanConfig::default().query_heading_offset_deg)]
    pub query_heading_offset_deg: f64,
    /// Where the reference path flies: `content` (the survey window whose views see the most
    /// texture and structure, never void), `cover` (the content's whole bounding box),
    /// `straight` (one leg over the most content), `auto` (`cover` where that sees content
    /// everywhere, as on the procedural city, else `content`).
    #[arg(long, value_enum, default_value = "auto")]
    pub prefer: PreferArg,
    #[command(flatten)]
    pub import: ImportArgs,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PreferArg {
    Auto,
    Content,
    Cover,
    Straight,
}

impl From<PreferArg> for Prefer {
    fn from(p: PreferArg) -> Prefer {
        match p {
            PreferArg::Auto => Prefer::Auto,
            PreferArg::Content => Prefer::Content,
            PreferArg::Cover => Prefer::Cover,
            PreferArg::Straight => Prefer::Straight,
        }
    }
}

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// Scene file (.gltf, .glb, .obj), or `city` / `city:SEED`.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// Trajectories to draw (`brown`, `yellow` or paths); default both.
    #[arg(long = "traj")]
    pub trajs: Vec<String>,
    /// The picture (PNG).
    #[arg(long)]
    pub out: PathBuf,
    /// Longer side of the picture, pixels.
    #[arg(long, default_value_t = MapConfig::default().max_side_px)]
    pub size: u32,
    /// Label every n-th reference pose.
    #[arg(long, default_value_t = 10)]
    pub label_every: u32,
    /// Tint the map with the planner's content score (magenta: nothing a detector can use,
    /// such as water or void; green: texture on relief), as `traj plan --prefer content` sees it.
    #[arg(long)]
    pub content: bool,
    #[command(flatten)]
    pub import: ImportArgs,
}

pub fn run(command: TrajCommand) -> anyhow::Result<()> {
    match command {
        TrajCommand::Plan(a) => plan_cmd(&a),
        TrajCommand::Show(a) => show(&a),
    }
}

fn plan_cmd(args: &PlanArgs) -> anyhow::Result<()> {
    let defaults = PlanConfig::default();
    let benchmark = args.preset.as_deref() == Some("benchmark");
    let pick = |given: u32, default: u32, preset: u32| if benchmark && given == default { preset } else { given };
    let query_positions = pick(args.query_positions, defaults.query_positions, 100);
    let reference_positions = pick(args.reference_positions, defaults.reference_positions, 500);
    let config = PlanConfig {
        altitude_m: args.altitude_m,
        reference_positions,
        query_positions,
        query_offset_m: args.query_offset_m,
        query_heading_offset_deg: args.query_heading_offset_deg,
        prefer: args.prefer.into(),
        ..PlanConfig::default()
    };
    // Every value here is a flag's: checked before the scene is loaded.
    config.validate().map_err(crate::exit::as_usage)?;
    let scene = prepare_scene(&args.scene, &args.import)?;
    let planned = plan(&scene.surface, &config).with_context(|| format!("planning over {}", scene.spec.label()))?;
    // Check what was planned the way `render` will.
    let brown = sample_checked(&planned.reference, &scene.surface)?;
    let yellow = sample_checked(&planned.query, &scene.surface)?;
    let indices = image_indices(&planned.query, &yellow, Some(&brown))?;
    crate::args::sweep(&args.out_dir, false);
    for t in [&planned.reference, &planned.query] {
        let path = args.out_dir.join(format!("{}.json", t.name));
        write_atomic(&path, ref_capture::plan::to_json(t)?.as_bytes())?;
        println!("wrote {}", path.display());
    }
    let step = planned.reference.length_m() / f64::from(config.reference_positions.max(2) - 1);
    println!(
        "{}: {} poses over {:.0} m ({} legs, a pose every {:.1} m), {:.0} m above ground, margin {:.0} m; {:?}: \
         content score {:.2}, footprints at least {:.0} % over content",
        planned.reference.name,
        brown.len(),
        planned.reference.length_m(),
        planned.legs,
        step,
        planned.altitude_m,
        planned.margin_m,
        planned.prefer,
        planned.content_score,
        100.0 * planned.min_coverage
    );
    println!(
        "{}: {} queries, {:.1} m beside and {:.1} degrees off {}, image indices {}",
        planned.query.name,
        yellow.len(),
        config.query_offset_m,
        config.query_heading_offset_deg,
        planned.reference.name,
        indices.iter().map(u32::to_string).collect::<Vec<_>>().join(" ")
    );
    Ok(())
}

fn show(args: &ShowArgs) -> anyhow::Result<()> {
    let scene = prepare_scene(&args.scene, &args.import)?;
    let names = if args.trajs.is_empty() { vec!["brown".to_owned(), "yellow".to_owned()] } else { args.trajs.clone() };
    let flights = Flights::new(&scene);
    let mut loaded = Vec::new();
    for arg in &names {
        let (t, source) = flights.resolve(arg)?;
        let poses = sample_checked(&t, &scene.surface)?;
        let reference = flights.reference_of(&t, &source)?;
        let indices = match &reference {
            Some(r) => image_indices(&t, &poses, Some(&sample_checked(r, &scene.surface)?))?,
            None => image_indices(&t, &poses, None)?,
        };
        loaded.push((t, poses, indices));
    }
    if loaded.is_empty() {
        usage!("nothing to draw");
    }
    const COLOURS: [[u8; 3]; 4] = [[150, 90, 40], [235, 190, 20], [40, 120, 220], [200, 40, 60]];
    let labels: Vec<String> = loaded
        .iter()
        .map(|(t, p, _)| match &t.index_from {
            Some(r) => format!("{} (query, {} poses, indexed by {r})", t.name, p.len()),
            None => format!("{} (reference, {} poses)", t.name, p.len()),
        })
        .collect();
    let tracks: Vec<MapTrack<'_>> = loaded
        .iter()
        .zip(&labels)
        .enumerate()
        .map(|(k, ((t, poses, indices), label))| MapTrack {
            name: label,
            rgb: COLOURS[k % COLOURS.len()],
            poses,
            image_indices: indices,
            label_every: if t.index_from.is_some() { 1 } else { args.label_every },
        })
        .collect();
    let config = MapConfig { max_side_px: args.size, ..MapConfig::default() };
    let scores = args.content.then(|| ref_capture::plan::content_scores(&scene.surface));
    let layer = scores.as_deref().map(|scores| ref_capture::map::ScoreLayer {
        scores,
        nx: scene.surface.nx,
        nz: scene.surface.nz,
    });
    let png = ref_capture::map::draw_map_over(&scene.raster, &scene.bounds, &tracks, &config, layer)
        .context("drawing the map")?;
    write_atomic(&args.out, &png)?;
    println!("wrote {}", args.out.display());
    Ok(())
}
