//! Stage 3: tile selection. The tile tree (explicit tiles, external tilesets, implicit
//! subtrees) is walked from the root with each tile's `world_from_tile = parent * transform`;
//! a tile is refined while its screen-space error exceeds the limit (or always, with
//! `finest`) and it has children. `REPLACE` tiles that refine give way to their children;
//! `ADD` tiles are kept as well. A tile whose content is an external tileset is always
//! entered (as Cesium does: the external root is its child). Nothing but JSON and subtrees is
//! read here, so the tile cap is checked before any content is loaded.

use crate::files::{Files, read_bounded, strip_query};
use crate::subtree::{self, Subtree, level_offset, morton};
use crate::tileset::{self, ImplicitJson, Refine, TileJson};
use crate::volume::Volume;
use crate::{ImplicitCoord, TilesError, TilesOptions};
use glam::DMat4;
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// External tilesets nested deeper than this are refused.
const MAX_EXTERNAL_DEPTH: usize = 32;
/// Tiles deeper than this (counting every tileset and implicit level) are refused.
const MAX_LEVEL: u32 = 256;
/// Most implicit levels (tile coordinates stay far inside u64).
const MAX_IMPLICIT_LEVELS: u32 = 30;
/// Most levels per subtree (bit counts stay inside u64).
const MAX_SUBTREE_LEVELS: u32 = 20;

/// One selected tile content, not yet read.
#[derive(Clone, Debug)]
pub(crate) struct Selected {
    /// The URI as written (templates filled in).
    pub uri: String,
    /// The resolved file.
    pub file: PathBuf,
    /// The tileset that names it.
    pub tileset: PathBuf,
    pub level: u32,
    pub geometric_error: f64,
    pub world_from_tile: DMat4,
    pub volume: Volume,
    pub implicit: Option<ImplicitCoord>,
}

/// What selection found.
#[derive(Debug)]
pub(crate) struct Selection {
    pub version: String,
    pub root_volume: Volume,
    pub root_world_from_tile: DMat4,
    pub selected: Vec<Selected>,
    pub visited: usize,
    pub external_tilesets: usize,
    pub subtrees: usize,
    pub warnings: Vec<String>,
}

struct Selector<'a> {
    files: &'a Files,
    options: &'a TilesOptions,
    top: PathBuf,
    chain: Vec<PathBuf>,
    out: Selection,
}

/// The implicit tiling of one tile, checked.
struct Implicit {
    tileset: PathBuf,
    octree: bool,
    subtree_levels: u32,
    available_levels: u32,
    subtree_uri: String,
    content_uris: Vec<String>,
    root_volume: Volume,
    root_error: f64,
    world_from_tile: DMat4,
    refine: Refine,
    base_level: u32,
}

#[derive(Clone, Copy)]
struct Coord {
    level: u32,
    x: u64,
    y: u64,
    z: u64,
}

fn fill_template(template: &str, c: Coord) -> String {
    template
        .replace("{level}", &c.level.to_string())
        .replace("{x}", &c.x.to_string())
        .replace("{y}", &c.y.to_string())
        .replace("{z}", &c.z.to_string())
}

/// Whether a content URI names a tileset JSON (an external tileset).
pub(crate) fn is_tileset_uri(uri: &str) -> bool {
    strip_query(uri).to_ascii_lowercase().ends_with(".json")
}

/// Reads the top tileset at `path` and selects tiles.
pub(crate) fn select(files: &Files, top: &Path, options: &TilesOptions) -> Result<Selection, TilesError> {
    let bytes = read_bounded(top, options.max_json_bytes, "tileset JSON")?;
    let ts = tileset::parse(top, &bytes)?;
    let root_world_from_tile = ts.root.transform(top, "root")?;
    let root_volume = ts.root.volume(top, "root")?;
    let mut s = Selector {
        files,
        options,
        top: top.to_owned(),
        chain: vec![top.to_owned()],
        out: Selection {
            version: ts.asset.version.clone(),
            root_volume,
            root_world_from_tile,
            selected: Vec::new(),
            visited: 0,
            external_tilesets: 0,
            subtrees: 0,
            warnings: Vec::new(),
        },
    };
    s.visit(&ts.root, top, DMat4::IDENTITY, Refine::Replace, 0, "root")?;
    Ok(s.out)
}

impl Selector<'_> {
    fn count_visit(&mut self) -> Result<(), TilesError> {
        self.out.visited += 1;
        if self.out.visited > self.options.max_visited_tiles {
            return Err(TilesError::TooManyVisited { path: self.top.clone(), cap: self.options.max_visited_tiles });
        }
        Ok(())
    }

    fn push(&mut self, s: Selected) -> Result<(), TilesError> {
        self.out.selected.push(s);
        if self.out.selected.len() > self.options.max_tiles {
            return Err(TilesError::TooManyTiles {
                path: self.top.clone(),
                count: self.out.selected.len(),
                cap: self.options.max_tiles,
            });
        }
        Ok(())
    }

    fn wants_refinement(&self, geometric_error: f64) -> bool {
        self.options.finest || self.options.sse_px(geometric_error) > self.options.max_sse_px
    }

    fn visit(
        &mut self,
        tile: &TileJson,
        ts: &Path,
        parent_world: DMat4,
        inherited: Refine,
        level: u32,
        name: &str,
    ) -> Result<(), TilesError> {
        if level > MAX_LEVEL {
            return Err(TilesError::bad_tile(ts, name, format!("tile tree deeper than {MAX_LEVEL} levels")));
        }
        let world = parent_world * tile.transform(ts, name)?;
        let volume = tile.volume(ts, name)?;
        let error = tile.geometric_error(ts, name)?;
        let refine = tile.refine(ts, name, inherited)?;
        if let Some(implicit) = &tile.implicit_tiling {
            return self.visit_implicit_root(tile, implicit, ts, world, volume, error, refine, level, name);
        }
        self.count_visit()?;
        let uris = tile.content_uris(ts, name)?;
        let (externals, contents): (Vec<String>, Vec<String>) = uris.into_iter().partition(|u| is_tileset_uri(u));
        let refines = self.wants_refinement(error) && (!tile.children.is_empty() || !externals.is_empty());
        if refine == Refine::Add || !refines {
            for uri in contents {
                let file = self.files.resolve(ts, &uri)?;
                self.push(Selected {
                    uri,
                    file,
                    tileset: ts.to_owned(),
                    level,
                    geometric_error: error,
                    world_from_tile: world,
                    volume,
                    implicit: None,
                })?;
            }
        }
        if refines {
            for (i, child) in tile.children.iter().enumerate() {
                self.visit(child, ts, world, refine, level + 1, &format!("{name}.children[{i}]"))?;
            }
        }
        for uri in externals {
            self.visit_external(ts, &uri, world, refine, level + 1)?;
        }
        Ok(())
    }

    fn visit_external(
        &mut self,
        ts: &Path,
        uri: &str,
        world: DMat4,
        refine: Refine,
        level: u32,
    ) -> Result<(), TilesError> {
        let file = self.files.resolve(ts, uri)?;
        let (canonical, bytes) = self.files.read(ts, uri, &file, self.options.max_json_bytes, "tileset JSON")?;
        if self.chain.contains(&canonical) {
            let mut chain = self.chain.clone();
            chain.push(canonical);
            return Err(TilesError::CyclicTileset { chain });
        }
        if self.chain.len() > MAX_EXTERNAL_DEPTH {
            return Err(TilesError::TooDeep { path: canonical, limit: MAX_EXTERNAL_DEPTH });
        }
        let external = tileset::parse(&canonical, &bytes)?;
        self.out.external_tilesets += 1;
        self.chain.push(canonical.clone());
        let result = self.visit(&external.root, &canonical, world, refine, level, "root");
        self.chain.pop();
        result
    }

    #[allow(clippy::too_many_arguments)]
    fn visit_implicit_root(
        &mut self,
        tile: &TileJson,
        implicit: &ImplicitJson,
        ts: &Path,
        world: DMat4,
        volume: Volume,
        error: f64,
        refine: Refine,
        level: u32,
        name: &str,
    ) -> Result<(), TilesError> {
        let bad = |problem: String| TilesError::bad_tile(ts, name, format!("implicitTiling: {problem}"));
        let octree = match implicit.subdivision_scheme.as_str() {
            "QUADTREE" => false,
            "OCTREE" => true,
            other => return Err(bad(format!("subdivisionScheme '{other}' (QUADTREE or OCTREE expected)"))),
        };
        let available_levels = match (implicit.available_levels, implicit.maximum_level) {
            (Some(a), _) => a,
            (None, Some(m)) => m.saturating_add(1),
            (None, None) => return Err(bad("availableLevels is missing".into())),
        };
        if available_levels == 0 || available_levels > MAX_IMPLICIT_LEVELS {
            return Err(bad(format!("availableLevels {available_levels} is not in 1..={MAX_IMPLICIT_LEVELS}")));
        }
        if implicit.subtree_levels == 0 || implicit.subtree_levels > MAX_SUBTREE_LEVELS {
            return Err(bad(format!("subtreeLevels {} is not in 1..={MAX_SUBTREE_LEVELS}", implicit.subtree_levels)));
        }
        if matches!(volume, Volume::Sphere { .. }) {
            return Err(TilesError::BoundingVolume {
                path: ts.to_owned(),
                tile: name.to_owned(),
                problem: "an implicit tile's root volume must be a box or a region (a sphere cannot be subdivided)"
                    .into(),
            });
        }
        if !tile.children.is_empty() {
            self.out.warnings.push(format!(
                "{}: {name}: {} explicit children of an implicit root ignored",
                ts.display(),
                tile.children.len()
            ));
        }
        let content_uris = tile.content_uris(ts, name)?;
        if content_uris.iter().any(|u| is_tileset_uri(u)) {
            return Err(bad("implicit content templates that name tilesets are not supported".into()));
        }
        let imp = Implicit {
            tileset: ts.to_owned(),
            octree,
            subtree_levels: implicit.subtree_levels,
            available_levels,
            subtree_uri: implicit.subtrees.uri.clone(),
            content_uris,
            root_volume: volume,
            root_error: error,
            world_from_tile: world,
            refine,
            base_level: level,
        };
        let root = Coord { level: 0, x: 0, y: 0, z: 0 };
        let subtree = self.load_subtree(&imp, root)?;
        if subtree.tiles.get(0) {
            self.visit_implicit(&imp, &subtree, root, root)?;
        }
        Ok(())
    }

    fn load_subtree(&mut self, imp: &Implicit, at: Coord) -> Result<Rc<Subtree>, TilesError> {
        let uri = fill_template(&imp.subtree_uri, at);
        let file = self.files.resolve(&imp.tileset, &uri)?;
        let (canonical, bytes) = self.files.read(&imp.tileset, &uri, &file, self.options.max_json_bytes, "subtree")?;
        self.out.subtrees += 1;
        let st = subtree::parse(
            self.files,
            &canonical,
            &bytes,
            subtree::Shape { levels: imp.subtree_levels, contents: imp.content_uris.len(), octree: imp.octree },
            self.options,
            &mut self.out.warnings,
        )?;
        Ok(Rc::new(st))
    }

    /// Visits available implicit tile `c` of the subtree rooted at `root`.
    fn visit_implicit(
        &mut self,
        imp: &Implicit,
        subtree: &Rc<Subtree>,
        root: Coord,
        c: Coord,
    ) -> Result<(), TilesError> {
        self.count_visit()?;
        let branching: u64 = if imp.octree { 8 } else { 4 };
        let local_level = c.level - root.level;
        let local = |v: u64, r: u64, l: u32| v - (r << l);
        let index = level_offset(local_level, branching)
            + morton(
                local(c.x, root.x, local_level),
                local(c.y, root.y, local_level),
                local(c.z, root.z, local_level),
                imp.octree,
            );
        let error = imp.root_error / f64::from(c.level).exp2();
        let volume = imp.root_volume.subdivide(c.level, c.x, c.y, c.z, imp.octree);

        let mut children: Vec<(Coord, Rc<Subtree>, Coord)> = Vec::new();
        if self.wants_refinement(error) && c.level + 1 < imp.available_levels {
            for k in 0..branching {
                let child = Coord {
                    level: c.level + 1,
                    x: 2 * c.x + (k & 1),
                    y: 2 * c.y + ((k >> 1) & 1),
                    z: if imp.octree { 2 * c.z + ((k >> 2) & 1) } else { 0 },
                };
                let cl = local_level + 1;
                let m = morton(
                    local(child.x, root.x, cl),
                    local(child.y, root.y, cl),
                    local(child.z, root.z, cl),
                    imp.octree,
                );
                if cl < imp.subtree_levels {
                    if subtree.tiles.get(level_offset(cl, branching) + m) {
                        children.push((child, subtree.clone(), root));
                    }
                } else if subtree.child_subtrees.get(m) {
                    let st = self.load_subtree(imp, child)?;
                    if st.tiles.get(0) {
                        children.push((child, st, child));
                    }
                }
            }
        }
        if imp.refine == Refine::Add || children.is_empty() {
            for (i, template) in imp.content_uris.iter().enumerate() {
                if subtree.contents.get(i).is_some_and(|a| a.get(index)) {
                    let uri = fill_template(template, c);
                    let file = self.files.resolve(&imp.tileset, &uri)?;
                    self.push(Selected {
                        uri,
                        file,
                        tileset: imp.tileset.clone(),
                        level: imp.base_level + c.level,
                        geometric_error: error,
                        world_from_tile: imp.world_from_tile,
                        volume,
                        implicit: Some(ImplicitCoord { level: c.level, x: c.x, y: c.y, z: c.z }),
                    })?;
                }
            }
        }
        for (child, st, child_root) in children {
            self.visit_implicit(imp, &st, child_root, child)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn templates_and_tileset_uris() {
        let c = Coord { level: 3, x: 5, y: 6, z: 0 };
        assert_eq!(fill_template("content/{level}__{x}_{y}.glb", c), "content/3__5_6.glb");
        assert!(is_tileset_uri("city/tileset.JSON?v=1"));
        assert!(!is_tileset_uri("a.b3dm"));
    }
}
