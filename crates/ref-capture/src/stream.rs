//! Scenes too large to hold at once: tiles loaded only when a view can see them.
//!
//! A tiled scene (`ref_import::tiled`) whose tiles do not fit the tile memory budget
//! ([`TileMemory`]) is not merged: [`TileStream::open`] reads each tile once for its bounds,
//! its place in the whole scene's numbering and the scene hash, a second time for the height
//! map and the hash of its images, and afterwards [`Scenery::view`] gives each batch of
//! cameras a scene composed ([`RasterScene::compose`]) of just the tiles one of them may see
//! (the frustum against the tile's bounds, the test the rasteriser culls chunks with), taken
//! from a cache of prepared tiles (geometry chunks, decoded textures and mip chains) that
//! evicts the least recently used tile when the budget is exceeded.
//!
//! What a view shows does not depend on this: the composed scene holds every chunk the view's
//! frustum does not reject, in the whole scene's order and numbering, so frames are bit for
//! bit those of the merged scene, and the scene hash is the merged scene's
//! ([`ref_dataset_format::hash::SceneHasher`]). The height map is drawn tile by tile into one
//! top-down camera and merged by depth per pixel (one sample per pixel, the nearest surface,
//! the earlier tile on a tie), which is what the merged render resolves. Sunlight with cast
//! shadows would see only the loaded tiles' casters: photogrammetry tiles are never lit (their
//! light is baked in), so no flight over them is.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use ref_dataset_format::hash::SceneHasher;
use ref_import::ImportOptions;
use ref_import::tiled::{TileList, TileSummary};
use ref_raster::{Camera, ComposePart, Frame, RasterConfig, RasterScene, may_see, render};
use ref_scene::{Bounds, Scene};
use serde::Serialize;

use crate::CaptureError;
use crate::surface::{GROUND_RADIUS_M, SURFACE_CELL_M, SurfaceMap};

/// Default tile memory budget: 2 GiB.
pub const DEFAULT_TILE_MEMORY_BYTES: u64 = 2 << 30;

/// How much of a tiled scene may be held at once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TileMemory {
    /// Merge every tile into one scene, whatever its size.
    All,
    /// Merge the tiles when they fit in this many bytes (decoded pixels and vertex arrays);
    /// otherwise stream them, caching prepared tiles up to about this many bytes.
    Budget(u64),
}

impl Default for TileMemory {
    fn default() -> Self {
        TileMemory::Budget(DEFAULT_TILE_MEMORY_BYTES)
    }
}

impl TileMemory {
    /// Parses `all` or a size in MiB.
    pub fn parse(s: &str) -> Result<TileMemory, String> {
        if s == "all" {
            return Ok(TileMemory::All);
        }
        match s.parse::<u64>() {
            Ok(mib) if (1..=1 << 30).contains(&mib) => Ok(TileMemory::Budget(mib << 20)),
            _ => Err(format!("`{s}`: expected `all` or a size in MiB (1 or more)")),
        }
    }
}

/// What the tile cache did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StreamStats {
    /// Tiles loaded from disk and prepared (both opening passes included).
    pub loads: u64,
    /// Tiles a view needed that were already cached.
    pub hits: u64,
    /// Tiles dropped from the cache.
    pub evictions: u64,
    /// Most bytes the cache held at once.
    pub peak_cached_bytes: u64,
    /// Seconds spent loading and preparing tiles.
    pub load_s: f64,
}

/// One tile of a stream: where it sits in the whole scene.
#[derive(Clone, Debug)]
struct StreamTile {
    mesh_base: u32,
    material_base: u32,
    /// Its bounds, padded by a little (so that rounding at the corners of the frustum test
    /// never leaves out a tile whose chunk a view draws); `None` for a tile with no vertices.
    padded: Option<(Vec3, Vec3)>,
}

#[derive(Debug, Default)]
struct Cache {
    /// Tile index: the prepared tile, its bytes, when it was last used.
    entries: BTreeMap<usize, (Arc<RasterScene>, u64, u64)>,
    clock: u64,
    bytes: u64,
    stats: StreamStats,
}

/// A tiled scene streamed from disk; see the module docs.
#[derive(Debug)]
pub struct TileStream {
    list: TileList,
    options: ImportOptions,
    tiles: Vec<StreamTile>,
    meshes: usize,
    materials: usize,
    bounds: (Vec3, Vec3),
    budget: u64,
    cache: Mutex<Cache>,
}

/// A tiled scene as [`TileStream::open`] found it.
#[derive(Debug)]
pub struct Opened {
    /// The tiles: merged into one scene when they fit the budget, else streamed.
    pub scene: OpenedScene,
    /// Per tile, what was loaded.
    pub tiles: Vec<TileSummary>,
}

/// See [`Opened`].
#[derive(Debug)]
pub enum OpenedScene {
    /// Every tile, merged (as `ref_import::tiled::load_tiles` gives them).
    Merged(Scene),
    /// Too large to merge.
    Streamed {
        /// The stream.
        stream: Box<TileStream>,
        /// The whole scene's hash ([`ref_dataset_format::hash::scene_hash`] of the merged scene).
        hash: String,
        /// The height map.
        surface: SurfaceMap,
        /// Bounds of the geometry.
        bounds: Bounds,
        /// Triangles.
        triangles: u64,
        /// The loaders' warnings.
        warnings: Vec<String>,
    },
}

/// Bytes a loaded tile holds: decoded pixels and vertex and index arrays.
fn scene_bytes(scene: &Scene) -> u64 {
    let pixels: usize = scene.images.iter().map(|i| i.pixels.len()).sum();
    let geometry: usize = scene.meshes.iter().map(ref_scene::Mesh::memory_bytes).sum();
    (pixels + geometry) as u64
}

fn tile_error(tile: &str, e: impl std::fmt::Display) -> CaptureError {
    CaptureError::invalid(format!("tile {tile}"), e.to_string())
}

impl TileStream {
    /// Reads the tiles of `list`: merged into one scene when they fit `memory`, else opened
    /// as a stream (see the module docs). Errors name the tile.
    pub fn open(list: TileList, options: &ImportOptions, memory: TileMemory) -> Result<Opened, CaptureError> {
        let budget = match memory {
            TileMemory::All => u64::MAX,
            TileMemory::Budget(b) => b,
        };
        let started = Instant::now();
        let mut kept: Option<Vec<Scene>> = Some(Vec::new());
        let mut kept_bytes = 0u64;
        let mut summaries = Vec::with_capacity(list.tiles.len());
        let mut tiles = Vec::with_capacity(list.tiles.len());
        let mut hasher = SceneHasher::default();
        let (mut materials, mut textures) = (Vec::new(), Vec::new());
        let (mut meshes, mut images) = (0u32, 0u32);
        let mut warnings = Vec::new();
        let mut bounds: Option<Bounds> = None;
        let mut triangles = 0u64;
        for source in &list.tiles {
            let (scene, summary) = ref_import::tiled::load_tile(source, options)?;
            let material_base = materials.len() as u32;
            let texture_base = textures.len() as u32;
            for m in &scene.meshes {
                hasher.mesh(m, m.material + material_base);
            }
            for m in &scene.materials {
                let mut m = m.clone();
                if let Some(t) = &mut m.base_color_texture {
                    t.texture += texture_base;
                }
                materials.push(m);
            }
            for t in &scene.textures {
                let mut t = t.clone();
                t.image += images;
                textures.push(t);
            }
            let tile_bounds = scene.bounds();
            let padded = tile_bounds.as_ref().map(|b| {
                let pad = Vec3::splat(0.01) + (b.max - b.min).abs() * 1e-4;
                (b.min - pad, b.max + pad)
            });
            if let Some(b) = tile_bounds {
                bounds = Some(bounds.map_or(b, |a| Bounds { min: a.min.min(b.min), max: a.max.max(b.max) }));
            }
            tiles.push(StreamTile { mesh_base: meshes, material_base, padded });
            meshes += scene.meshes.len() as u32;
            images += scene.images.len() as u32;
            triangles += scene.triangle_count() as u64;
            warnings.extend(scene.warnings.iter().map(|w| w.message.clone()));
            summaries.push(summary);
            kept_bytes += scene_bytes(&scene);
            match &mut kept {
                Some(k) if kept_bytes <= budget => k.push(scene),
                _ => kept = None,
            }
        }
        if let Some(kept) = kept {
            let mut scene = Scene::default();
            for part in kept {
                scene.append(part);
            }
            return Ok(Opened { scene: OpenedScene::Merged(scene), tiles: summaries });
        }
        let Some(bounds) = bounds else {
            return Err(CaptureError::invalid("tiles", "the scene has no geometry"));
        };
        for m in &materials {
            hasher.material(m);
        }
        for t in &textures {
            hasher.texture(t);
        }
        let stream = TileStream {
            list,
            options: options.clone(),
            tiles,
            meshes: meshes as usize,
            materials: materials.len(),
            bounds: (bounds.min, bounds.max),
            budget,
            cache: Mutex::new(Cache::default()),
        };
        {
            let mut cache = stream.lock();
            cache.stats.loads += stream.tiles.len() as u64;
            cache.stats.load_s += started.elapsed().as_secs_f64();
        }
        // Second pass: the images (for the hash) and the height map, tile by tile; tiles are
        // kept in the cache while it has room, for the first views.
        let surface = SurfaceMap::render_with(&bounds, SURFACE_CELL_M, GROUND_RADIUS_M, |camera, config| {
            let mut merged: Option<Frame> = None;
            for k in 0..stream.tiles.len() {
                let (scene, _) = stream.load(k)?;
                for i in &scene.images {
                    hasher.image(i);
                }
                let t0 = Instant::now();
                let raster = Arc::new(RasterScene::new(&scene).map_err(|e| tile_error(&stream.list.tiles[k].name, e))?);
                drop(scene);
                stream.lock().stats.load_s += t0.elapsed().as_secs_f64();
                if stream.tiles[k].padded.is_some_and(|(lo, hi)| may_see(camera, lo, hi)) {
                    let part = [ComposePart {
                        scene: &raster,
                        mesh_base: stream.tiles[k].mesh_base,
                        material_base: stream.tiles[k].material_base,
                    }];
                    let one = RasterScene::compose(&part, stream.meshes, stream.materials, Some(stream.bounds))?;
                    merge_into(&mut merged, render(&one, camera, config)?);
                }
                stream.keep_if_room(k, raster);
            }
            match merged {
                Some(m) => Ok(m),
                None => Err(CaptureError::invalid("tiles", "no tile is in view of the height map")),
            }
        })?;
        let hash = hasher.finish();
        Ok(Opened {
            scene: OpenedScene::Streamed { stream: Box::new(stream), hash, bounds, surface, triangles, warnings },
            tiles: summaries,
        })
    }

    /// Caches prepared tile `k` if that keeps the cache within budget.
    fn keep_if_room(&self, k: usize, raster: Arc<RasterScene>) {
        let bytes = raster.memory_bytes() as u64;
        let mut cache = self.lock();
        if cache.bytes + bytes <= self.budget {
            cache.bytes += bytes;
            let now = cache.clock;
            cache.entries.insert(k, (raster, bytes, now));
            cache.stats.peak_cached_bytes = cache.stats.peak_cached_bytes.max(cache.bytes);
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Cache> {
        self.cache.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Tiles in the stream.
    pub fn tile_count(&self) -> usize {
        self.tiles.len()
    }

    /// What the cache has done so far.
    pub fn stats(&self) -> StreamStats {
        self.lock().stats
    }

    /// Loads tile `k` from disk (counted in the stats).
    fn load(&self, k: usize) -> Result<(Scene, TileSummary), CaptureError> {
        let started = Instant::now();
        let loaded = ref_import::tiled::load_tile(&self.list.tiles[k], &self.options)?;
        let mut cache = self.lock();
        cache.stats.loads += 1;
        cache.stats.load_s += started.elapsed().as_secs_f64();
        Ok(loaded)
    }

    /// Tile `k` prepared for the rasteriser.
    fn prepare(&self, k: usize) -> Result<Arc<RasterScene>, CaptureError> {
        let (scene, _) = self.load(k)?;
        let started = Instant::now();
        let raster = RasterScene::new(&scene).map_err(|e| tile_error(&self.list.tiles[k].name, e))?;
        self.lock().stats.load_s += started.elapsed().as_secs_f64();
        Ok(Arc::new(raster))
    }

    /// The prepared tiles `need` (ascending), from the cache or loaded (in parallel) and
    /// cached; then least recently used tiles outside `need` are dropped until the cache is
    /// within budget.
    fn fetch(&self, need: &[usize]) -> Result<Vec<Arc<RasterScene>>, CaptureError> {
        let missing: Vec<usize> = {
            let mut cache = self.lock();
            cache.clock += 1;
            let now = cache.clock;
            let mut missing = Vec::new();
            for &k in need {
                match cache.entries.get_mut(&k) {
                    Some(e) => e.2 = now,
                    None => missing.push(k),
                }
            }
            cache.stats.hits += (need.len() - missing.len()) as u64;
            missing
        };
        let loaded: Vec<(usize, Arc<RasterScene>)> =
            missing.par_iter().map(|&k| Ok((k, self.prepare(k)?))).collect::<Result<_, CaptureError>>()?;
        let mut cache = self.lock();
        let now = cache.clock;
        for (k, raster) in loaded {
            let bytes = raster.memory_bytes() as u64;
            cache.bytes += bytes;
            cache.entries.insert(k, (raster, bytes, now));
        }
        cache.stats.peak_cached_bytes = cache.stats.peak_cached_bytes.max(cache.bytes);
        while cache.bytes > self.budget {
            let Some((&k, _)) =
                cache.entries.iter().filter(|(k, _)| need.binary_search(k).is_err()).min_by_key(|e| e.1.2)
            else {
                break;
            };
            if let Some((_, bytes, _)) = cache.entries.remove(&k) {
                cache.bytes -= bytes;
                cache.stats.evictions += 1;
            }
        }
        need.iter()
            .map(|k| {
                cache
                    .entries
                    .get(k)
                    .map(|e| e.0.clone())
                    .ok_or_else(|| CaptureError::invalid("tile cache", format!("tile {k} was evicted while in use")))
            })
            .collect()
    }

    /// The scene of tiles `need` (ascending), composed in the whole scene's numbering.
    fn compose(&self, need: &[usize]) -> Result<RasterScene, CaptureError> {
        let prepared = self.fetch(need)?;
        let parts: Vec<ComposePart<'_>> = need
            .iter()
            .zip(&prepared)
            .map(|(&k, scene)| ComposePart {
                scene,
                mesh_base: self.tiles[k].mesh_base,
                material_base: self.tiles[k].material_base,
            })
            .collect();
        Ok(RasterScene::compose(&parts, self.meshes, self.materials, Some(self.bounds))?)
    }

    /// Tiles one of `cameras` may see, ascending.
    fn visible(&self, cameras: &[Camera]) -> Vec<usize> {
        (0..self.tiles.len())
            .filter(|&k| self.tiles[k].padded.is_some_and(|(lo, hi)| cameras.iter().any(|c| may_see(c, lo, hi))))
            .collect()
    }

    /// `camera`'s view rendered one tile at a time and merged by depth per pixel (the nearest
    /// surface; on a tie, the earlier tile): with one sample per pixel, what the merged scene
    /// renders.
    fn render_merged(&self, camera: &Camera, config: &RasterConfig) -> Result<Frame, CaptureError> {
        let mut merged: Option<Frame> = None;
        for k in self.visible(std::slice::from_ref(camera)) {
            merge_into(&mut merged, render(&self.compose(&[k])?, camera, config)?);
        }
        match merged {
            Some(m) => Ok(m),
            None => Ok(render(&RasterScene::compose(&[], self.meshes, self.materials, None)?, camera, config)?),
        }
    }
}

/// Adds a frame rendered from one tile to the depth merge of the tiles before it.
fn merge_into(merged: &mut Option<Frame>, frame: Frame) {
    match merged {
        None => *merged = Some(frame),
        Some(m) => merge_nearest(m, &frame),
    }
}

/// Takes from `other` every pixel where it shows a nearer surface than `into`.
fn merge_nearest(into: &mut Frame, other: &Frame) {
    for i in 0..into.depth_m.len() {
        let d = other.depth_m[i];
        if d > 0.0 && (into.depth_m[i] <= 0.0 || d < into.depth_m[i]) {
            into.depth_m[i] = d;
            into.rgb[i * 3..i * 3 + 3].copy_from_slice(&other.rgb[i * 3..i * 3 + 3]);
            into.mesh_id[i] = other.mesh_id[i];
            into.material_id[i] = other.material_id[i];
            if let (Some(a), Some(b)) = (&mut into.linear_rgb, &other.linear_rgb) {
                a[i * 3..i * 3 + 3].copy_from_slice(&b[i * 3..i * 3 + 3]);
            }
        }
    }
    into.stats.add(&other.stats);
}

/// A scene for the rasteriser: prepared whole, or streamed tile by tile.
#[derive(Debug)]
pub enum Scenery {
    /// The whole scene, prepared once.
    Whole(RasterScene),
    /// Tiles loaded as views need them.
    Streamed(Box<TileStream>),
}

impl From<RasterScene> for Scenery {
    fn from(scene: RasterScene) -> Self {
        Scenery::Whole(scene)
    }
}

impl Scenery {
    /// What `cameras` may see, for rendering them (the whole scene, or the tiles they may see
    /// composed).
    pub fn view(&self, cameras: &[Camera]) -> Result<Cow<'_, RasterScene>, CaptureError> {
        match self {
            Scenery::Whole(s) => Ok(Cow::Borrowed(s)),
            Scenery::Streamed(t) => Ok(Cow::Owned(t.compose(&t.visible(cameras))?)),
        }
    }

    /// Renders one view of a whole-scene picture (the height map, the trajectory map). A
    /// streamed scene is drawn tile by tile and merged by depth: exact with one sample per
    /// pixel; with more, pixels on tile seams are resolved per tile.
    pub fn render_picture(&self, camera: &Camera, config: &RasterConfig) -> Result<Frame, CaptureError> {
        match self {
            Scenery::Whole(s) => Ok(render(s, camera, config)?),
            Scenery::Streamed(t) => t.render_merged(camera, config),
        }
    }

    /// The tile cache's counters (`None` for a whole scene).
    pub fn stream_stats(&self) -> Option<StreamStats> {
        match self {
            Scenery::Whole(_) => None,
            Scenery::Streamed(t) => Some(t.stats()),
        }
    }
}
