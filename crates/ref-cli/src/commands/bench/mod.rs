//! `ref-dataset bench render`: rasteriser throughput on a scene, for a rig of downward views.
//!
//! Renders the paper's 8-camera rig (yaws 0, 15, 30, 45, 60, 75, 90, 180 degrees, looking
//! straight down) from above the scene centre, `--repeats` times after one warm-up, and
//! reports rig frames/s, views/s, Mpix/s, Msamples/s and triangles/s (median and best).
//! `--write-views` writes the same cameras in the views format of `bench/llvmpipe_render.py`,
//! so a peer renderer can draw exactly the same frames.

mod benchmark;
mod compare;
mod extract;

use crate::args::{AaArg, ImportArgs, parse_size};
use crate::exit::usage;
use anyhow::{Context as _, bail};
use clap::{Args, Subcommand};
use glam::DVec3;
use ref_capture::scene::{DEFAULT_SCENE, SceneSpec};
use ref_conditions::Flight;
use ref_dataset_format::write_atomic;
use ref_raster::{Camera, RasterConfig, RasterScene, render_views};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Rasteriser throughput for the 8-camera rig over a scene.
    Render(RenderArgs),
    /// Feature-extraction time per image for one method.
    Extract(extract::ExtractBenchArgs),
    /// The whole default benchmark from nothing (render both flights, evaluate each method
    /// with a fresh feature cache), timed stage by stage.
    Benchmark(benchmark::BenchmarkArgs),
    /// Two runs side by side (fp32 and bf16, two verifiers, two versions): the retrieval
    /// decisions that differ, per angle, and with `--cache` how far the features moved.
    Compare(compare::CompareArgs),
    /// Recall over repeated runs that differ in one thing, such as a network's training seed:
    /// per angle the mean, standard deviation, range and each run's Recall@N.
    Spread(compare::SpreadArgs),
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Scene file (.gltf, .glb, .obj), or `city` / `city:SEED` [default: city].
    #[arg(long)]
    pub scene: Option<String>,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480")]
    pub size: String,
    /// Samples per pixel (1, 2, 4, 8, 16).
    #[arg(long, default_value_t = RasterConfig::default().samples)]
    pub samples: u32,
    /// Anti-aliasing mode.
    #[arg(long, value_enum, default_value = "msaa")]
    pub aa: AaArg,
    /// Horizontal field of view in degrees (77.32 gives fx = 400 px at 640 px).
    #[arg(long, default_value_t = 77.3196, value_parser = crate::args::fov_deg)]
    pub fov_x_deg: f64,
    /// Height of the cameras above the top of the scene's bounds, metres.
    #[arg(long, default_value_t = 120.0, value_parser = crate::args::height_m)]
    pub altitude_m: f64,
    /// Timed rig frames (after one warm-up frame).
    #[arg(long, default_value_t = 10)]
    pub repeats: u32,
    /// Render the cameras of a views file (the format `--write-views` writes; its `scene`
    /// is used unless `--scene` is given) instead of the default rig.
    #[arg(long, conflicts_with = "write_views")]
    pub views_file: Option<PathBuf>,
    /// Write the cameras as a views file for `bench/llvmpipe_render.py` (the embedded city
    /// is exported next to it as a GLB).
    #[arg(long)]
    pub write_views: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Time the whole image under flight conditions (a preset or file): lit shading and
    /// shadows, then the camera and the air (`ref-sensor`), as `render` makes each image.
    /// Without it, the rasteriser alone.
    #[arg(long)]
    pub conditions: Option<String>,
    /// Which flight of the preset: reference or query.
    #[arg(long, default_value = "query", value_parser = ["reference", "query"])]
    pub flight: String,
    #[command(flatten)]
    pub import: ImportArgs,
}

#[derive(Debug, Serialize)]
struct Report {
    scene: String,
    conditions: Option<String>,
    scene_triangles: usize,
    chunks: usize,
    texture_mib: f64,
    width: u32,
    height: u32,
    samples: u32,
    antialiasing: String,
    views_per_rig_frame: usize,
    repeats: u32,
    threads: usize,
    prepare_s: f64,
    warmup_s: f64,
    rig_frame_s_median: f64,
    rig_frame_s_min: f64,
    rig_frames_per_s: f64,
    views_per_s: f64,
    mpix_per_s: f64,
    msamples_per_s: f64,
    mtriangles_submitted_per_s: f64,
    mtriangles_rasterised_per_s: f64,
    triangles_submitted_per_view: f64,
    triangles_rasterised_per_view: f64,
    shader_invocations_per_view: f64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ViewsFile {
    scene: String,
    width: u32,
    height: u32,
    samples: u32,
    repeats: u32,
    views: Vec<ViewEntry>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ViewEntry {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    near_m: f64,
    far_m: f64,
    world_from_camera: [[f64; 4]; 4],
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Render(args) => render(&args),
        BenchCommand::Extract(args) => extract::run(&args),
        BenchCommand::Benchmark(args) => benchmark::run(&args),
        BenchCommand::Compare(args) => compare::run(&args),
        BenchCommand::Spread(args) => compare::spread(&args),
    }
}

/// The paper's reference rig above the centre of `bounds`, flying towards world -Z (so the
/// yaw-0 image has world +X to the right and -Z up).
fn rig_cameras(bounds: &ref_scene::Bounds, width: u32, height: u32, fov_x_deg: f64, altitude_m: f64) -> Vec<Camera> {
    let c = bounds.center().as_dvec3();
    let pose = ref_rig::DronePose {
        index: 0,
        distance_m: 0.0,
        position: DVec3::new(c.x, f64::from(bounds.max.y) + altitude_m, c.z),
        pitch_rad: 0.0,
        roll_rad: 0.0,
        heading_rad: std::f64::consts::FRAC_PI_2,
    };
    let mut rig = ref_rig::Rig::reference();
    rig.model = ref_rig::CameraModel {
        width,
        height,
        fov_x_deg,
        near_m: 1.0,
        far_m: altitude_m + f64::from(bounds.size().y) + 10_000.0,
    };
    rig.cameras(pose.world_from_body())
}

fn render(args: &RenderArgs) -> anyhow::Result<()> {
    let (width, height) = parse_size("--size", &args.size)?;
    if args.repeats == 0 {
        usage!("--repeats must be at least 1");
    }
    let views = match &args.views_file {
        Some(path) => Some(read_views(path)?),
        None => None,
    };
    let scene_arg = match (&args.scene, &views) {
        (Some(s), _) => s.clone(),
        (None, Some((_, scene))) => scene.clone(),
        (None, None) => DEFAULT_SCENE.to_owned(),
    };
    let (width, height, samples) = match &views {
        Some((file, _)) => (file.width, file.height, file.samples),
        None => (width, height, args.samples),
    };
    let config = RasterConfig { samples, antialiasing: args.aa.into(), ..RasterConfig::default() };
    // A views file is an input; without one the samples are the command line's.
    config.validate().map_err(|e| if views.is_some() { anyhow::Error::from(e) } else { crate::exit::as_usage(e) })?;
    let spec = SceneSpec::parse(&scene_arg).map_err(crate::exit::as_usage)?;
    let scene = spec.load(&args.import.options(&scene_arg)).with_context(|| format!("loading {}", spec.label()))?;
    let bounds = scene.bounds().with_context(|| format!("{}: the scene has no geometry", spec.label()))?;
    let cameras = match &views {
        Some((file, _)) => file
            .views
            .iter()
            .map(|v| view_camera(v, file.width, file.height))
            .collect::<anyhow::Result<Vec<_>>>()
            .with_context(|| format!("{}", args.views_file.as_deref().unwrap_or(Path::new("")).display()))?,
        None => rig_cameras(&bounds, width, height, args.fov_x_deg, args.altitude_m),
    };
    if cameras.is_empty() {
        bail!("no views to render");
    }

    if let Some(path) = &args.write_views {
        write_views(path, &spec, &scene, &cameras, args)?;
    }

    let t = Instant::now();
    let prepared = RasterScene::new(&scene).with_context(|| format!("preparing {}", spec.label()))?;
    let prepare_s = t.elapsed().as_secs_f64();
    let conditions = match &args.conditions {
        Some(c) => {
            let flight = if args.flight == "reference" { Flight::Reference } else { Flight::Query };
            Some(ref_conditions::resolve(c, flight)?)
        }
        None => None,
    };
    let procedural = matches!(spec, SceneSpec::City { .. });
    // Shares the prepared chunks and textures (a clone copies only per-mesh records).
    let scenery = ref_capture::stream::Scenery::Whole(prepared.clone());
    let draw = || -> anyhow::Result<Vec<ref_raster::Frame>> {
        match &conditions {
            None => Ok(render_views(&prepared, &cameras, &config)?),
            // Developed images carry no counters: the statistics come from a plain render.
            Some(c) if c.renders_plain() => Ok(render_views(&prepared, &cameras, &config)?),
            Some(c) => {
                let velocity = DVec3::new(0.0, 0.0, -c.viewpoint.speed_m_s);
                let views: Vec<(Camera, DVec3, String)> =
                    cameras.iter().enumerate().map(|(k, cam)| (*cam, velocity, format!("view{k}"))).collect();
                let developed = ref_capture::conditions::render_developed(&scenery, &config, c, procedural, &views)?;
                std::hint::black_box(developed);
                Ok(Vec::new())
            }
        }
    };
    let t = Instant::now();
    let mut warm = draw().context("rendering")?;
    let warmup_s = t.elapsed().as_secs_f64();
    if warm.is_empty() {
        warm = render_views(&prepared, &cameras, &config).context("rendering")?;
    }
    let mut times = Vec::with_capacity(args.repeats as usize);
    for _ in 0..args.repeats {
        let t = Instant::now();
        let frames = draw().context("rendering")?;
        times.push(t.elapsed().as_secs_f64());
        std::hint::black_box(frames);
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let min = times[0];
    let views = cameras.len() as f64;
    let sum = |f: &dyn Fn(&ref_raster::FrameStats) -> u64| warm.iter().map(|fr| f(&fr.stats)).sum::<u64>() as f64;
    let submitted = sum(&|s| s.triangles_submitted);
    let rasterised = sum(&|s| s.triangles_rasterised);
    let shaded = sum(&|s| s.shader_invocations);
    let pixels = f64::from(width) * f64::from(height) * views;
    let report = Report {
        scene: spec.label(),
        conditions: conditions.as_ref().map(|c| c.name.clone()),
        scene_triangles: prepared.triangle_count(),
        chunks: prepared.chunk_count(),
        texture_mib: prepared.texture_bytes() as f64 / (1024.0 * 1024.0),
        width,
        height,
        samples: config.samples,
        antialiasing: format!("{:?}", config.antialiasing).to_lowercase(),
        views_per_rig_frame: cameras.len(),
        repeats: args.repeats,
        threads: rayon::current_num_threads(),
        prepare_s,
        warmup_s,
        rig_frame_s_median: median,
        rig_frame_s_min: min,
        rig_frames_per_s: 1.0 / median,
        views_per_s: views / median,
        mpix_per_s: pixels / median / 1e6,
        msamples_per_s: pixels * f64::from(config.samples) / median / 1e6,
        mtriangles_submitted_per_s: submitted / median / 1e6,
        mtriangles_rasterised_per_s: rasterised / median / 1e6,
        triangles_submitted_per_view: submitted / views,
        triangles_rasterised_per_view: rasterised / views,
        shader_invocations_per_view: shaded / views,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

fn print_report(r: &Report) {
    println!(
        "scene        {} ({} triangles, {} chunks, textures {:.1} MiB)",
        r.scene, r.scene_triangles, r.chunks, r.texture_mib
    );
    if let Some(c) = &r.conditions {
        println!("conditions   {c} (lit shading, shadows, camera and air as rendered)");
    }
    println!(
        "rig          {} views of {}x{}, {} samples ({}), {} threads",
        r.views_per_rig_frame, r.width, r.height, r.samples, r.antialiasing, r.threads
    );
    println!("prepare      {:.3} s (chunks, mip chains); warm-up rig frame {:.3} s", r.prepare_s, r.warmup_s);
    println!(
        "rig frame    {:.1} ms median, {:.1} ms best of {}  ->  {:.2} rig frames/s, {:.1} views/s",
        r.rig_frame_s_median * 1e3,
        r.rig_frame_s_min * 1e3,
        r.repeats,
        r.rig_frames_per_s,
        r.views_per_s
    );
    println!("throughput   {:.1} Mpix/s, {:.1} Msamples/s", r.mpix_per_s, r.msamples_per_s);
    println!(
        "triangles    {:.2} M/s submitted ({:.0} per view), {:.2} M/s rasterised ({:.0} per view)",
        r.mtriangles_submitted_per_s,
        r.triangles_submitted_per_view,
        r.mtriangles_rasterised_per_s,
        r.triangles_rasterised_per_view
    );
    println!("shading      {:.0} shader invocations per view", r.shader_invocations_per_view);
}

/// Reads a views file; returns it and its scene path resolved against the file's folder.
fn read_views(path: &Path) -> anyhow::Result<(ViewsFile, String)> {
    let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let file: ViewsFile =
        serde_json::from_str(&text).with_context(|| format!("{}: not a views file", path.display()))?;
    let scene = Path::new(&file.scene);
    let scene = if scene.is_relative() && file.scene != DEFAULT_SCENE && !file.scene.starts_with("city:") {
        path.parent().unwrap_or(Path::new(".")).join(scene).display().to_string()
    } else {
        file.scene.clone()
    };
    Ok((file, scene))
}

fn view_camera(v: &ViewEntry, width: u32, height: u32) -> anyhow::Result<Camera> {
    let m = v.world_from_camera;
    if m[3] != [0.0, 0.0, 0.0, 1.0] {
        bail!("world_from_camera: the last row must be [0, 0, 0, 1]");
    }
    let col = |j: usize| DVec3::new(m[0][j], m[1][j], m[2][j]);
    let camera = Camera {
        width,
        height,
        fx_px: v.fx,
        fy_px: v.fy,
        cx_px: v.cx,
        cy_px: v.cy,
        near_m: v.near_m,
        far_m: v.far_m,
        world_from_camera: glam::DAffine3::from_cols(col(0), col(1), col(2), col(3)),
    };
    camera.validate()?;
    Ok(camera)
}

fn write_views(
    path: &Path,
    spec: &SceneSpec,
    scene: &ref_scene::Scene,
    cameras: &[Camera],
    args: &RenderArgs,
) -> anyhow::Result<()> {
    let scene_path = match spec {
        SceneSpec::File(p) => std::fs::canonicalize(p).with_context(|| format!("{}: cannot resolve", p.display()))?,
        SceneSpec::City { .. } | SceneSpec::Tiles(_) | SceneSpec::Tileset(_) => {
            let glb = path.with_extension("glb");
            let options = ref_import::export::ExportOptions {
                generator: format!("ref-dataset {}", env!("CARGO_PKG_VERSION")),
                ..ref_import::export::ExportOptions::default()
            };
            let bytes = ref_import::export::write_glb(scene, &options).context("exporting the city for the peer")?;
            write_atomic(&glb, &bytes)?;
            std::fs::canonicalize(&glb).with_context(|| format!("{}: cannot resolve", glb.display()))?
        }
    };
    let views = cameras
        .iter()
        .map(|c| {
            let m = c.world_from_camera;
            let row = |i: usize| [m.matrix3.x_axis[i], m.matrix3.y_axis[i], m.matrix3.z_axis[i], m.translation[i]];
            ViewEntry {
                fx: c.fx_px,
                fy: c.fy_px,
                cx: c.cx_px,
                cy: c.cy_px,
                near_m: c.near_m,
                far_m: c.far_m,
                world_from_camera: [row(0), row(1), row(2), [0.0, 0.0, 0.0, 1.0]],
            }
        })
        .collect();
    let file = ViewsFile {
        scene: scene_path.display().to_string(),
        width: cameras[0].width,
        height: cameras[0].height,
        samples: args.samples,
        repeats: args.repeats,
        views,
    };
    Ok(write_atomic(path, serde_json::to_string_pretty(&file)?.as_bytes())?)
}
