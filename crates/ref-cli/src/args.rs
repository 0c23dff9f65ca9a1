//! Argument types shared by several commands, and the conversions from them to the
//! libraries' settings. Commands import these, never each other.

use crate::exit::usage;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use ref_capture::scene::{PrepareStage, PreparedScene};
use ref_import::{ImportOptions, ObjMaterialMode, UpAxis};
use ref_methods::{Descriptors, ExtractorConfig, Kind, Scales};

/// Up axis of OBJ files (glTF is always Y-up).
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum UpArg {
    /// +Y up (OBJ convention).
    Y,
    /// +Z up (photogrammetry and GIS exports, e.g. Helsinki, UrbanScene3D).
    Z,
}

impl From<UpArg> for UpAxis {
    fn from(up: UpArg) -> UpAxis {
        match up {
            UpArg::Y => UpAxis::Y,
            UpArg::Z => UpAxis::Z,
        }
    }
}

/// Shading of OBJ materials.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ObjMaterialsArg {
    /// Textured materials unlit (photo textures), others lit.
    Auto,
    /// All lit.
    Lit,
    /// All unlit.
    Unlit,
}

/// Options shared by every command that loads a scene.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// Up axis of OBJ files [default: z for a photogrammetry export (a folder with a
    /// metadata.xml, or tiles inside one), y otherwise].
    #[arg(long, value_enum)]
    pub up: Option<UpArg>,
    /// Shading of OBJ materials.
    #[arg(long, value_enum, default_value = "auto")]
    pub obj_materials: ObjMaterialsArg,
    /// Level of detail of each tile of a tiled scene: `finest`, `coarsest`, a level number
    /// (the nearest level each tile has), or `gsd:M`, the coarsest level whose texels are no
    /// larger than M metres (the rig's ground sampling distance: altitude x 2 tan(fov/2) /
    /// width, e.g. gsd:0.19 at 60 m with 90 degrees over 640 px).
    #[arg(long, default_value = "finest", value_parser = parse_lod)]
    pub lod: ref_import::tiled::Lod,
    /// 3D Tiles: refine tiles as the default camera sees them from this distance, metres (the
    /// flight's height above the content).
    #[arg(long, default_value_t = ref_import::TilesetSelection::default().distance_m, value_parser = distance_m)]
    pub tiles_distance_m: f64,
    /// 3D Tiles: largest screen-space error of a selected tile, pixels (Cesium's 16).
    #[arg(long, default_value_t = ref_import::TilesetSelection::default().max_sse_px, value_parser = error_px)]
    pub tiles_sse_px: f64,
    /// 3D Tiles: every leaf tile, whatever its error.
    #[arg(long)]
    pub tiles_finest: bool,
    /// Memory for a tiled scene's tiles, MiB, or `all`: tiles that fit are merged into one
    /// scene; larger scenes are streamed, each view loading only the tiles it may see, with
    /// prepared tiles cached up to this size (the images are the same either way).
    #[arg(long, default_value = "2048", value_parser = ref_capture::stream::TileMemory::parse)]
    pub tile_memory: ref_capture::stream::TileMemory,
}

fn parse_lod(s: &str) -> Result<ref_import::tiled::Lod, String> {
    use ref_import::tiled::Lod;
    if let Some(g) = s.strip_prefix("gsd:") {
        return match g.parse::<f64>() {
            Ok(m) if m.is_finite() && (0.001..=1000.0).contains(&m) => Ok(Lod::Gsd((m * 1000.0).round() as u32)),
            _ => Err(format!("`{s}`: expected gsd:METRES_PER_PIXEL between 0.001 and 1000, e.g. gsd:0.1")),
        };
    }
    match s {
        "finest" => Ok(Lod::Finest),
        "coarsest" => Ok(Lod::Coarsest),
        n => n
            .parse()
            .map(Lod::Level)
            .map_err(|_| format!("`{n}`: expected finest, coarsest, a level number or gsd:METRES_PER_PIXEL")),
    }
}

impl ImportArgs {
    /// The import settings for `scene_arg` (its up axis when `--up` is not given).
    pub fn options(&self, scene_arg: &str) -> ImportOptions {
        let up = match self.up {
            Some(up) => up.into(),
            None if ref_import::tiled::is_export(scene_arg) => UpAxis::Z,
            None => UpAxis::Y,
        };
        ImportOptions {
            up,
            obj_materials: match self.obj_materials {
                ObjMaterialsArg::Auto => ObjMaterialMode::Auto,
                ObjMaterialsArg::Lit => ObjMaterialMode::Lit,
                ObjMaterialsArg::Unlit => ObjMaterialMode::Unlit,
            },
            lod: self.lod,
            tileset: ref_import::TilesetSelection {
                distance_m: self.tiles_distance_m,
                max_sse_px: self.tiles_sse_px,
                finest: self.tiles_finest,
            },
        }
    }
}

/// Anti-aliasing mode.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum AaArg {
    /// Multisampling (shade once per pixel).
    Msaa,
    /// Supersampling (shade every sample).
    Ssaa,
}

impl From<AaArg> for ref_raster::AntiAliasing {
    fn from(aa: AaArg) -> ref_raster::AntiAliasing {
        match aa {
            AaArg::Msaa => ref_raster::AntiAliasing::Msaa,
            AaArg::Ssaa => ref_raster::AntiAliasing::Ssaa,
        }
    }
}

/// Depth storage.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum DepthArg {
    /// 16-bit PNG in fixed units (recorded in intrinsics.json).
    Png16,
    /// NumPy float32 metres.
    Npy,
    /// No depth (no overlap ground truth).
    None,
}

impl From<DepthArg> for ref_dataset_format::depth::DepthFormat {
    fn from(d: DepthArg) -> Self {
        use ref_dataset_format::depth::DepthFormat;
        match d {
            DepthArg::Png16 => DepthFormat::Png16,
            DepthArg::Npy => DepthFormat::Npy,
            DepthArg::None => DepthFormat::None,
        }
    }
}

/// Parses `WIDTHxHEIGHT`; `flag` names the option in the error.
pub fn parse_size(flag: &str, s: &str) -> anyhow::Result<(u32, u32)> {
    let parse = || -> Option<(u32, u32)> {
        let (w, h) = s.split_once(['x', 'X'])?;
        Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
    };
    match parse() {
        Some((w, h)) if w > 0 && h > 0 => Ok((w, h)),
        _ => usage!("{flag} '{s}': expected WIDTHxHEIGHT, e.g. 640x480"),
    }
}

/// A JSON settings file, or the defaults without one.
pub fn read_config<T: serde::de::DeserializeOwned + Default>(path: Option<&Path>) -> anyhow::Result<T> {
    Ok(ref_methods::read_settings(path)?)
}

/// Loads and prepares a scene argument for capture, printing the loader's warnings; errors say
/// which stage failed.
pub fn prepare_scene(scene_arg: &str, import: &ImportArgs) -> anyhow::Result<PreparedScene> {
    let label = ref_capture::scene::SceneSpec::parse(scene_arg).map_err(crate::exit::as_usage)?.label();
    let prepared = PreparedScene::prepare_with(scene_arg, &import.options(scene_arg), import.tile_memory).map_err(
        |(stage, e)| {
            let what = match stage {
                PrepareStage::Load => format!("loading {label}"),
                PrepareStage::Empty => return anyhow::anyhow!("{label}: the scene has no geometry"),
                PrepareStage::Raster => format!("preparing {label}"),
                PrepareStage::Surface => format!("height map of {label}"),
            };
            anyhow::Error::new(e).context(what)
        },
    )?;
    for w in &prepared.warnings {
        eprintln!("warning: {label}: {w}");
    }
    Ok(prepared)
}

/// Locks an output folder (or `part` of it) for this command; a stale lock left by a killed
/// run is taken over with a warning.
pub fn lock(dir: &Path, part: Option<&str>, command: &str) -> anyhow::Result<ref_dataset_format::DirLock> {
    let lock = ref_dataset_format::DirLock::acquire(dir, part, command)?;
    if let Some(w) = &lock.took_over {
        eprintln!("warning: {w}");
    }
    note_removed(dir, lock.removed_temporaries);
    Ok(lock)
}

/// Removes the temporary files that killed runs of this host left in the folder holding
/// `file` (an output written outside a locked folder: an archive, a plan, a checkpoint).
pub fn sweep_beside(file: &Path) {
    let dir = match file.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    sweep(dir, false);
}

/// Removes the temporary files that killed runs of this host left under `dir` (with its
/// subfolders when `recursive`), saying how many.
pub fn sweep(dir: &Path, recursive: bool) {
    note_removed(dir, ref_dataset_format::remove_stale_temporaries(dir, recursive));
}

fn note_removed(dir: &Path, n: usize) {
    if n > 0 {
        eprintln!("note: {}: removed {n} temporary file(s) that killed runs left", dir.display());
    }
}

/// Most keypoints per image `--top-k` takes.
pub const MAX_TOP_K: u64 = 1_000_000;
/// Most threads `--jobs` takes.
pub const MAX_JOBS: u64 = 1024;

/// `--top-k`: 1..=[`MAX_TOP_K`].
pub fn keypoints() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..=MAX_TOP_K)
}

/// `--jobs`: 1..=[`MAX_JOBS`].
pub fn threads() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..=MAX_JOBS)
}

/// A finite number in `(lo, hi]` (`lo_open`) or `[lo, hi]`.
pub fn number_in(s: &str, lo: f64, hi: f64, lo_open: bool) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number"))?;
    let ok = v.is_finite() && v <= hi && if lo_open { v > lo } else { v >= lo };
    if !ok {
        let open = if lo_open { "(" } else { "[" };
        return Err(format!("{s} is outside {open}{lo}, {hi}]"));
    }
    Ok(v)
}

/// A distance in metres: (0, 10,000 km].
pub fn distance_m(s: &str) -> Result<f64, String> {
    number_in(s, 0.0, 1e7, true)
}

/// A screen-space error in pixels: (0, 10,000].
pub fn error_px(s: &str) -> Result<f64, String> {
    number_in(s, 0.0, 1e4, true)
}

/// A field of view in degrees: (0, 179].
pub fn fov_deg(s: &str) -> Result<f64, String> {
    number_in(s, 0.0, 179.0, true)
}

/// A height above the scene, metres: (0, 10,000].
pub fn height_m(s: &str) -> Result<f64, String> {
    number_in(s, 0.0, 1e4, true)
}

/// A learning rate: (0, 1].
#[cfg(feature = "train")]
pub fn learning_rate(s: &str) -> Result<f64, String> {
    number_in(s, 0.0, 1.0, true)
}

/// Extractor kinds on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum KindArg {
    /// R2D2 (naver/r2d2 checkpoints, e.g. r2d2_WASF_N16.pt).
    R2d2,
    /// ReF, the C8-steerable network (e2cnn state dict, exported filters or safetensors).
    Ref,
    /// RoRD / D2-Net (`{'model': state_dict}` checkpoints such as rord.pth or d2_tf.pth), or
    /// the shipped RoRD-style network (R2D2 architecture, reported as `rord-style`).
    Rord,
    /// SIFT, as OpenCV computes it (no weights).
    Sift,
}

impl From<KindArg> for Kind {
    fn from(k: KindArg) -> Kind {
        match k {
            KindArg::R2d2 => Kind::R2d2,
            KindArg::Ref => Kind::Ref,
            KindArg::Rord => Kind::Rord,
            KindArg::Sift => Kind::Sift,
        }
    }
}

/// One extractor (`extract`, `bench extract`).
#[derive(Debug, Args, Clone)]
pub struct ExtractorArgs {
    /// Feature method.
    #[arg(long, value_enum)]
    pub method: KindArg,
    /// Network weights (required for r2d2; ref and rord default to the shipped
    /// weights/ref.safetensors and weights/rord-style.safetensors).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Keep at most this many keypoints per image (best scores).
    #[arg(long, value_parser = keypoints())]
    pub top_k: Option<usize>,
    /// R2D2 / ReF: one full-resolution level instead of the official pyramid.
    #[arg(long)]
    pub single_scale: bool,
    /// ReF: unpooled descriptors (8 orientation channels per field, 512-D for the published
    /// architecture) instead of the rotation-invariant pooled ones.
    #[arg(long)]
    pub unpooled: bool,
    /// A JSON file with the method's full settings (`NetConfig` or `SiftConfig`); the flags
    /// above override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Networks: the convolutions' arithmetic. `bf16` rounds weights and activations to
    /// bfloat16 and sums in fp32 (AVX-512 BF16 CPUs only; faster, features differ slightly
    /// and are cached apart; see docs/benchmarks.md).
    #[arg(long, value_enum, default_value_t = PrecisionArg::Fp32)]
    pub precision: PrecisionArg,
}

/// `--precision`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PrecisionArg {
    /// fp32 products and sums, as the reference implementations.
    Fp32,
    /// bf16 products with fp32 sums.
    Bf16,
}

impl From<PrecisionArg> for ref_methods::Precision {
    fn from(p: PrecisionArg) -> Self {
        match p {
            PrecisionArg::Fp32 => ref_methods::Precision::Fp32,
            PrecisionArg::Bf16 => ref_methods::Precision::Bf16,
        }
    }
}

impl ExtractorArgs {
    /// The extractor's configuration.
    pub fn config(&self) -> ExtractorConfig {
        ExtractorConfig {
            kind: self.method.into(),
            weights: self.weights.clone(),
            top_k: self.top_k,
            scales: if self.single_scale { Scales::Single } else { Scales::Pyramid },
            descriptors: if self.unpooled { Descriptors::Unpooled } else { Descriptors::Pooled },
            settings: self.config.clone(),
            precision: self.precision.into(),
            shipped: None,
        }
    }

    /// Builds the extractor.
    pub fn build(&self) -> anyhow::Result<Box<dyn ref_features::FeatureExtractor>> {
        Ok(self.config().build()?)
    }

    /// The configuration `eval --method <this kind>` resolves for the same flags: eval's
    /// default of [`EVAL_TOP_K`] keypoints and the shipped weights' resolved path, so that
    /// `extract --cache` fills exactly the feature-cache entries `eval` reads.
    pub fn eval_config(&self) -> anyhow::Result<ExtractorConfig> {
        let mut c = self.config();
        c.top_k = c.top_k.or(Some(EVAL_TOP_K));
        if c.kind != Kind::Sift && c.weights.is_none() {
            c.weights = Some(c.resolved_weights()?);
        }
        Ok(c)
    }
}

/// Keypoints per image `eval` keeps unless told otherwise.
pub const EVAL_TOP_K: usize = 2048;

/// Methods and the settings they share (`eval`, `match`, `mma`).
#[derive(Debug, Args, Clone)]
pub struct MethodArgs {
    /// Methods, comma-separated: presets (`ref`, `rord-style` or `rord`, `r2d2`, `sift`,
    /// `ensemble` = ReF + RoRD-style, `ref-rotation-prior`), `a+b` for the ensemble of any extractors, or method files
    /// (.toml, .json); `ref-dataset methods` lists the presets.
    #[arg(long, default_value = "ensemble")]
    pub method: String,
    /// Weights per network, `NAME=PATH` (repeatable), or one PATH when one network is used
    /// [default: ref and rord use the shipped weights/ref.safetensors and
    /// weights/rord-style.safetensors; r2d2 has none].
    #[arg(long)]
    pub weights: Vec<String>,
    /// Keypoints per image (best scores).
    #[arg(long, default_value_t = EVAL_TOP_K, value_parser = keypoints())]
    pub top_k: usize,
    /// R2D2 / ReF: one full-resolution level instead of the official pyramid.
    #[arg(long)]
    pub single_scale: bool,
    /// Threads for extraction and matching.
    #[arg(long, value_parser = threads())]
    pub jobs: Option<usize>,
    /// The networks' convolution arithmetic (SIFT is unaffected). `bf16` rounds weights and
    /// activations to bfloat16 and sums in fp32 (AVX-512 BF16 CPUs only; faster, features
    /// differ slightly and are cached apart; see docs/benchmarks.md).
    #[arg(long, value_enum, default_value_t = PrecisionArg::Fp32)]
    pub precision: PrecisionArg,
}

impl MethodArgs {
    /// Resolves the methods and builds their extractors.
    pub fn build(&self) -> anyhow::Result<ref_methods::MethodSet> {
        let configs = self
            .method
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(ref_methods::parse_method)
            .collect::<Result<Vec<_>, _>>()?;
        let overrides = ref_methods::Overrides {
            top_k: Some(self.top_k),
            single_scale: self.single_scale,
            precision: (self.precision == PrecisionArg::Bf16).then_some(ref_methods::Precision::Bf16),
            ..Default::default()
        }
        .with_weights(&self.weights);
        ref_methods::MethodSet::build(&configs, &overrides).context("building the methods")
    }
}

/// The variable that makes `ref-dataset` a child that only walks one HDF5 file
/// ([`hdf5_child`]): set by [`hdf5_readable`].
pub const HDF5_CHILD: &str = "REF_DATASET_HDF5_WALK";

/// The memory the child of [`hdf5_readable`] may use (`RLIMIT_DATA`): a metadata walk of a
/// real hloc file needs a few megabytes; a 27 KB file the `hloc` fuzz target found makes
/// libhdf5 1.10 allocate 4.2 GB over 10 s while opening it.
pub const HDF5_WALK_MEMORY: u64 = 1 << 30;

/// The time the child of [`hdf5_readable`] may take.
pub const HDF5_WALK_SECONDS: u64 = 300;

/// Whether libhdf5 survives reading `path`'s metadata: [`ref_hloc::walk`] runs in a child
/// process of this binary first, bounded to [`HDF5_WALK_MEMORY`] of memory and
/// [`HDF5_WALK_SECONDS`], and only a file it read completely is opened by this process. A file
/// on which libhdf5 1.10 crashes (a null read while it lists a group, found by the `hloc` fuzz
/// target), runs out of the bound or out of time is refused as damaged (exit 4); one the walk
/// rejects cleanly is refused with the walk's own error (exit 3, the file and group named).
pub fn hdf5_readable(path: &Path) -> anyhow::Result<()> {
    use std::io::Read as _;
    let exe = std::env::current_exe().context("cannot find this program to check an HDF5 file")?;
    let mut child = std::process::Command::new(exe)
        .env(HDF5_CHILD, path)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .with_context(|| format!("{}: cannot start the check of this HDF5 file", path.display()))?;
    // The child's message, read as it comes (libhdf5 may print a long error stack: a full pipe
    // would stall the child), the first 4 KiB kept.
    let reader = child.stderr.take().map(|mut err| {
        std::thread::spawn(move || {
            let mut kept = Vec::new();
            let mut buf = [0u8; 8192];
            while let Ok(n @ 1..) = err.read(&mut buf) {
                kept.extend_from_slice(&buf[..n.min(4096usize.saturating_sub(kept.len()))]);
            }
            String::from_utf8_lossy(&kept).into_owned()
        })
    });
    let start = std::time::Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break Some(status),
            Ok(None) if start.elapsed().as_secs() >= HDF5_WALK_SECONDS => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            Ok(None) => std::thread::sleep(std::time::Duration::from_millis(5)),
            Err(e) => return Err(anyhow::anyhow!("{}: cannot check this HDF5 file: {e}", path.display())),
        }
    };
    let message = reader.and_then(|r| r.join().ok()).unwrap_or_default();
    let damaged = |problem: String| -> anyhow::Error {
        ref_dataset_format::FormatError::Damaged { path: path.to_owned(), problem }.into()
    };
    let Some(status) = status else {
        return Err(damaged(format!(
            "a damaged HDF5 file: libhdf5 did not finish reading its groups and datasets in {HDF5_WALK_SECONDS} s"
        )));
    };
    // Rust's allocator aborts with "memory allocation of N bytes failed"; libhdf5's failures
    // are marked by the child.
    if message.contains("memory allocation of") || message.contains(OUT_OF_MEMORY) {
        return Err(damaged(format!(
            "a damaged HDF5 file: reading its groups and datasets needs more than {} MiB of memory",
            HDF5_WALK_MEMORY >> 20
        )));
    }
    if status.code().is_none() {
        use std::os::unix::process::ExitStatusExt as _;
        let signal = status.signal().map_or_else(|| "a signal".to_string(), |s| format!("signal {s}"));
        return Err(damaged(format!(
            "a damaged HDF5 file: libhdf5 crashed ({signal}) reading its groups and datasets"
        )));
    }
    match message.trim() {
        _ if status.success() => Ok(()),
        "" => Err(anyhow::anyhow!("{}: not a readable HDF5 file", path.display())),
        m => Err(anyhow::anyhow!("{m}")),
    }
}

/// What the child of [`hdf5_readable`] prints when libhdf5 reports that memory ran out.
const OUT_OF_MEMORY: &str = "out of the walk's memory";

/// The child of [`hdf5_readable`]: bounds its own memory, walks the file, and exits 0 when
/// libhdf5 read it all, or 1 with the walk's error on stderr.
pub fn hdf5_child(path: &Path) -> std::process::ExitCode {
    let limit = rustix::process::Rlimit { current: Some(HDF5_WALK_MEMORY), maximum: Some(HDF5_WALK_MEMORY) };
    if let Err(e) = rustix::process::setrlimit(rustix::process::Resource::Data, limit) {
        eprintln!("{}: cannot bound the memory of the check of this HDF5 file: {e}", path.display());
        return std::process::ExitCode::FAILURE;
    }
    match ref_hloc::walk(path) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let text = e.to_string();
            // libhdf5's own words for a failed allocation, under the bound above.
            let oom = ["allocation failed", "unable to allocate", "out of memory", "after h5mm_", "h5mm_malloc"];
            let lower = text.to_lowercase();
            if oom.iter().any(|w| lower.contains(w)) {
                eprintln!("{OUT_OF_MEMORY}: {text}");
            } else {
                eprintln!("{text}");
            }
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `extract --cache --method K` must fill the very entries `eval --method K` reads: the
    /// same resolved configuration, hence the same fingerprint.
    #[test]
    fn extract_for_the_cache_resolves_what_eval_does() {
        for (kind, method) in [(KindArg::Sift, "sift"), (KindArg::Ref, "ref"), (KindArg::Rord, "rord")] {
            let ex = ExtractorArgs {
                method: kind,
                weights: None,
                top_k: None,
                single_scale: false,
                unpooled: false,
                config: None,
                precision: PrecisionArg::Fp32,
            };
            let ev = MethodArgs {
                method: method.into(),
                weights: Vec::new(),
                top_k: EVAL_TOP_K,
                single_scale: false,
                jobs: None,
                precision: PrecisionArg::Fp32,
            };
            let set = ev.build().unwrap_or_else(|e| panic!("{method}: {e:#}"));
            let mine = ex.eval_config().unwrap_or_else(|e| panic!("{method}: {e:#}"));
            assert_eq!(mine, set.extractors[0].0, "{method}");
            let built = mine.build().unwrap_or_else(|e| panic!("{method}: {e}"));
            assert_eq!(built.fingerprint(), set.extractors[0].1.fingerprint(), "{method}");
            // A negative control: another keypoint budget is another cache entry.
            let fewer = ExtractorArgs { top_k: Some(64), ..ex };
            assert_ne!(fewer.eval_config().ok().map(|c| c.top_k), Some(mine.top_k), "{method}");
        }
    }
}
