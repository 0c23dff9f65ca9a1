//! `ref-dataset scene info|synth`.

use crate::args::{ImportArgs, UpArg};
use crate::exit::usage;
use anyhow::Context as _;
use clap::{Args, Subcommand, ValueEnum};
use ref_capture::scene::{DEFAULT_SCENE, SceneSpec};
use ref_dataset_format::write_atomic;
use ref_scene::Scene;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Subcommand)]
pub enum SceneCommand {
    /// Print triangles, vertices, materials, textures, bounds, memory and warnings.
    Info(InfoArgs),
    /// Generate the procedural city (or a benchmark tile) and write it as GLB or OBJ.
    Synth(SynthArgs),
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Scene file (.gltf, .glb, .obj), or `city` / `city:SEED` for the procedural city.
    #[arg(default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub import: ImportArgs,
}

/// What `scene synth` generates.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SynthKind {
    /// The procedural textured city (the embedded default scene).
    City,
    /// A photogrammetry-like heightfield tile with one large texture atlas (for load and
    /// memory benchmarks: `--triangles 10000000 --texture-px 16384`).
    Tile,
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// What to generate.
    #[arg(long, value_enum, default_value = "city")]
    pub kind: SynthKind,
    /// Seed of the layout and textures.
    #[arg(long, default_value_t = ref_synth::CityConfig::default().seed)]
    pub seed: u64,
    /// Output path: `.glb`, or `.obj` (written with its `.mtl` and textures beside it).
    #[arg(long, default_value = "scenes/city.glb")]
    pub out: PathBuf,
    /// Encode textures as JPEG with this quality (1-100) instead of lossless PNG.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=100))]
    pub jpeg: Option<u8>,
    /// Texture side in pixels (city default 512, tile default 16384).
    #[arg(long)]
    pub texture_px: Option<u32>,
    /// Side of the square scene in metres (city default 600, tile default 250).
    #[arg(long)]
    pub size_m: Option<f32>,
    /// Triangle count of a tile (default 10 million).
    #[arg(long, default_value_t = ref_synth::TileConfig::default().triangles)]
    pub triangles: u64,
    /// Up axis of an `.obj` output.
    #[arg(long, value_enum, default_value = "y")]
    pub up: UpArg,
    /// With `--kind tile`: a city of N x N tiles side by side, written into the folder
    /// `--out` as `Tile_+00I_+00J/Tile_+00I_+00J.obj` (a tiled scene, as photogrammetry
    /// exports are), each its own seed (`--seed` plus its index) and texture.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub grid: Option<u32>,
}

pub fn run(command: SceneCommand) -> anyhow::Result<()> {
    match command {
        SceneCommand::Info(args) => info(&args),
        SceneCommand::Synth(args) => synth(&args),
    }
}

#[derive(Debug, Serialize)]
struct Info<'a> {
    scene: String,
    #[serde(flatten)]
    summary: ref_scene::summary::SceneSummary<'a>,
    load_seconds: f64,
    /// Peak resident memory of this process so far (Linux `VmHWM`), when available.
    peak_rss_bytes: Option<u64>,
    /// A tiled scene's frame (its SRS and origin).
    #[serde(skip_serializing_if = "Option::is_none")]
    frame: Option<ref_dataset_format::manifest::FrameRecord>,
    /// A tiled scene's tiles.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    tiles: Vec<ref_dataset_format::manifest::TileRecord>,
}

/// Peak resident set size of this process (Linux `/proc/self/status` `VmHWM`).
fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

fn describe(label: String, scene: &Scene, load_seconds: f64) -> Info<'_> {
    Info {
        scene: label,
        summary: ref_scene::summary::SceneSummary::of(scene),
        load_seconds,
        peak_rss_bytes: peak_rss_bytes(),
        frame: None,
        tiles: Vec::new(),
    }
}

fn mib(bytes: usize) -> String {
    format!("{:.1} MiB", bytes as f64 / (1024.0 * 1024.0))
}

fn info(args: &InfoArgs) -> anyhow::Result<()> {
    let spec = SceneSpec::parse(&args.scene).map_err(crate::exit::as_usage)?;
    let start = Instant::now();
    let (scene, tiled) = spec.load_with_tiles(&args.import.options(&args.scene))?;
    let seconds = start.elapsed().as_secs_f64();
    let mut info = describe(spec.label(), &scene, seconds);
    if let Some((frame, tiles)) = tiled {
        info.frame = Some(frame);
        info.tiles = tiles;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&info)?);
        return Ok(());
    }
    println!("scene      {}", info.scene);
    if !info.tiles.is_empty() {
        println!("tiles      {}", info.tiles.len());
        for t in &info.tiles {
            let lod = t.lod.map(|l| format!(", level {l}")).unwrap_or_default();
            println!("  {}: {} triangles from {} file(s){lod}", t.name, t.triangles, t.files.len());
        }
    }
    if let Some(f) = &info.frame {
        println!(
            "frame      SRS {} origin ({}, {}, {}); {}",
            f.srs.as_deref().unwrap_or("(none stated)"),
            f.srs_origin[0],
            f.srs_origin[1],
            f.srs_origin[2],
            f.srs_from_scene
        );
    }
    println!("meshes     {}", info.summary.meshes);
    println!("triangles  {}", info.summary.triangles);
    println!("vertices   {}", info.summary.vertices);
    if let Some(b) = &info.summary.bounds {
        let f = |v: [f32; 3]| format!("({:.3}, {:.3}, {:.3})", v[0], v[1], v[2]);
        println!("bounds     min {} max {} m", f(b.min_m), f(b.max_m));
        println!("size       {} m (x, y up, z)", f(b.size_m));
    }
    println!("materials  {}", info.summary.materials.len());
    for (i, m) in info.summary.materials.iter().enumerate() {
        let tex = m
            .texture
            .map_or("no texture".to_owned(), |t| format!("texture {t} (TEXCOORD_{})", m.tex_coord.unwrap_or(0)));
        let shading = if m.unlit { "unlit" } else { "lit" };
        println!("  [{i}] {}: {tex}, {shading}, alpha {:?}", m.name, m.alpha_mode);
    }
    println!("textures   {}", info.summary.textures.len());
    for (i, t) in info.summary.textures.iter().enumerate() {
        println!(
            "  [{i}] {} (image '{}'): {}x{} {:?}, wrap {:?}/{:?}, min {:?}, mag {:?}",
            t.name,
            t.image,
            t.width,
            t.height,
            t.format,
            t.sampler.wrap_s,
            t.sampler.wrap_t,
            t.sampler.min_filter,
            t.sampler.mag_filter
        );
    }
    println!(
        "memory     {} geometry + {} textures ({} with mipmaps)",
        mib(info.summary.memory.geometry_bytes),
        mib(info.summary.memory.texture_bytes),
        mib(info.summary.memory.texture_with_mips_bytes)
    );
    println!("load time  {seconds:.2} s");
    if let Some(peak) = info.peak_rss_bytes {
        println!("peak RSS   {}", mib(peak as usize));
    }
    println!("warnings   {}", info.summary.warnings.len());
    for w in info.summary.warnings {
        println!("  - {w}");
    }
    Ok(())
}

/// `scene synth --kind tile --grid N`: N x N tiles into a new folder.
fn synth_grid(args: &SynthArgs, n: u32) -> anyhow::Result<()> {
    if !matches!(args.kind, SynthKind::Tile) {
        usage!("--grid makes a tiled scene of benchmark tiles: give it with --kind tile");
    }
    if args.out.extension().is_some() || args.out.exists() {
        usage!("--out {}: with --grid give a new folder (no extension) for the tiles", args.out.display());
    }
    let d = ref_synth::TileConfig::default();
    let size_m = args.size_m.unwrap_or(d.size_m);
    let tmp = ref_dataset_format::temporary_sibling(&args.out)?;
    let options = ref_import::ObjExportOptions { up: args.up.into(), jpeg_quality: args.jpeg };
    let result = (|| -> anyhow::Result<(u64, u64)> {
        let (mut triangles, mut bytes) = (0u64, 0u64);
        for j in 0..n {
            for i in 0..n {
                let config = ref_synth::TileConfig {
                    seed: args.seed.wrapping_add(u64::from(j * n + i)),
                    triangles: args.triangles,
                    texture_px: args.texture_px.unwrap_or(d.texture_px),
                    size_m,
                };
                let mut scene = ref_synth::tile(&config)
                    .map_err(|e| crate::exit::as_usage(anyhow::Error::new(e).context("generating a benchmark tile")))?;
                let centre = |k: u32| (k as f32 + 0.5 - n as f32 / 2.0) * size_m;
                let offset = glam::Vec3::new(centre(i), 0.0, centre(j));
                for mesh in &mut scene.meshes {
                    for p in &mut mesh.positions {
                        *p += offset;
                    }
                }
                let name = format!("Tile_+{i:03}_+{j:03}");
                let dir = tmp.join(&name);
                std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create folder", dir.display()))?;
                ref_import::write_obj(&scene, &dir.join(format!("{name}.obj")), &options)?;
                triangles += scene.triangle_count() as u64;
                for entry in std::fs::read_dir(&dir).with_context(|| format!("{}: cannot list", dir.display()))? {
                    bytes += entry?.metadata()?.len();
                }
                eprint!("\rscene synth: tile {} of {}", j * n + i + 1, n * n);
            }
        }
        eprintln!();
        std::fs::rename(&tmp, &args.out)
            .with_context(|| format!("{}: cannot move the tiles into place", args.out.display()))?;
        Ok((triangles, bytes))
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    let (triangles, bytes) = result?;
    println!(
        "wrote {} ({} tiles, {triangles} triangles, {:.1} MiB)",
        args.out.display(),
        n * n,
        bytes as f64 / (1024.0 * 1024.0)
    );
    Ok(())
}

fn synth(args: &SynthArgs) -> anyhow::Result<()> {
    if let Some(n) = args.grid {
        return synth_grid(args, n);
    }
    let ext = args.out.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    if ext != "glb" && ext != "obj" {
        usage!("--out {}: give a name ending in .glb or .obj (the formats scene synth writes)", args.out.display());
    }
    let scene = match args.kind {
        SynthKind::City => {
            let d = ref_synth::CityConfig::default();
            let config = ref_synth::CityConfig {
                seed: args.seed,
                size_m: args.size_m.unwrap_or(d.size_m),
                texture_px: args.texture_px.unwrap_or(d.texture_px),
                ..d
            };
            ref_synth::generate(&config)
                .with_context(|| format!("generating the procedural city (seed {})", args.seed))?
        }
        SynthKind::Tile => {
            let d = ref_synth::TileConfig::default();
            let config = ref_synth::TileConfig {
                seed: args.seed,
                triangles: args.triangles,
                texture_px: args.texture_px.unwrap_or(d.texture_px),
                size_m: args.size_m.unwrap_or(d.size_m),
            };
            ref_synth::tile(&config)
                .map_err(|e| crate::exit::as_usage(anyhow::Error::new(e).context("generating the benchmark tile")))?
        }
    };
    let is_obj = ext == "obj";
    let size = if is_obj {
        write_obj_atomic(
            &scene,
            &args.out,
            &ref_import::ObjExportOptions { up: args.up.into(), jpeg_quality: args.jpeg },
        )?
    } else {
        let options = ref_import::export::ExportOptions {
            image_encoding: match args.jpeg {
                Some(quality) => ref_import::export::ImageEncoding::Jpeg { quality },
                None => ref_import::export::ImageEncoding::Png,
            },
            generator: format!("ref-dataset {} (scene synth --seed {})", env!("CARGO_PKG_VERSION"), args.seed),
        };
        let glb = ref_import::export::write_glb(&scene, &options).context("encoding the scene as GLB")?;
        write_atomic(&args.out, &glb)?;
        glb.len()
    };
    println!(
        "wrote {} ({} triangles, {} textures, {:.1} MiB)",
        args.out.display(),
        scene.triangle_count(),
        scene.textures.len(),
        size as f64 / (1024.0 * 1024.0)
    );
    Ok(())
}

/// Writes the OBJ, MTL and textures into a temporary sibling folder, then moves each into
/// place; returns the total size.
fn write_obj_atomic(
    scene: &Scene,
    out: &std::path::Path,
    options: &ref_import::ObjExportOptions,
) -> anyhow::Result<usize> {
    let dir = match out.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create folder", dir.display()))?;
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = ref_dataset_format::temporary_sibling(out)?;
    let result = (|| {
        std::fs::create_dir_all(&tmp).with_context(|| format!("{}: cannot create folder", tmp.display()))?;
        ref_import::write_obj(scene, &tmp.join(&name), options)?;
        let mut total = 0;
        for entry in std::fs::read_dir(&tmp).with_context(|| format!("{}: cannot list", tmp.display()))? {
            let entry = entry?;
            total += entry.metadata()?.len() as usize;
            let target = dir.join(entry.file_name());
            std::fs::rename(entry.path(), &target)
                .with_context(|| format!("{}: cannot move into place", target.display()))?;
        }
        Ok(total)
    })();
    let _ = std::fs::remove_dir_all(&tmp);
    result
}
