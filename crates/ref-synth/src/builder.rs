//! Mesh building helpers: the material and atlas catalogue, a triangle-soup builder that
//! orients every face towards a given outward direction, and the scene assembler that bins
//! geometry by (category, material, spatial chunk) and emits the meshes in a fixed order.

use crate::geom::Rect;
use glam::{Vec2, Vec3, Vec4};
use std::collections::BTreeMap;

/// Materials of the city; the discriminant is the index of the material, of its texture and
/// of its image in the [`ref_scene::Scene`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) enum Mat {
    Asphalt,
    Pavement,
    Grass,
    RoofTiles,
    Gravel,
    Membrane,
    Metal,
    FacadeA,
    FacadeB,
    Water,
    Foliage,
    Cobble,
    Concrete,
    Props,
}

impl Mat {
    /// Every material, in index order.
    pub(crate) const ALL: [Mat; 14] = [
        Mat::Asphalt,
        Mat::Pavement,
        Mat::Grass,
        Mat::RoofTiles,
        Mat::Gravel,
        Mat::Membrane,
        Mat::Metal,
        Mat::FacadeA,
        Mat::FacadeB,
        Mat::Water,
        Mat::Foliage,
        Mat::Cobble,
        Mat::Concrete,
        Mat::Props,
    ];

    /// Short name used for materials, textures and images.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Mat::Asphalt => "asphalt",
            Mat::Pavement => "pavement",
            Mat::Grass => "grass",
            Mat::RoofTiles => "roof_tiles",
            Mat::Gravel => "roof_gravel",
            Mat::Membrane => "roof_membrane",
            Mat::Metal => "roof_metal",
            Mat::FacadeA => "facade_plaster",
            Mat::FacadeB => "facade_office",
            Mat::Water => "water",
            Mat::Foliage => "foliage",
            Mat::Cobble => "cobble",
            Mat::Concrete => "concrete",
            Mat::Props => "props_atlas",
        }
    }

    /// World size in metres covered by one repeat of the texture (for tiled materials).
    pub(crate) fn tile_m(self) -> f32 {
        match self {
            Mat::Asphalt => 24.0,
            Mat::Pavement => 12.0,
            Mat::Grass => 16.0,
            Mat::RoofTiles => 8.0,
            Mat::Gravel => 12.0,
            Mat::Membrane => 16.0,
            Mat::Metal => 8.0,
            Mat::FacadeA | Mat::FacadeB => 12.0,
            Mat::Water => 24.0,
            Mat::Foliage => 6.0,
            Mat::Cobble => 8.0,
            Mat::Concrete => 8.0,
            Mat::Props => 1.0,
        }
    }
}

/// Cells of the 4x4 props atlas ([`Mat::Props`]), row-major.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Cell {
    Paint,
    PaintYellow,
    Manhole,
    Drain,
    CarPaint,
    CarGlass,
    Solar,
    AcTop,
    Skylight,
    Bark,
    SheetMetal,
    Wood,
    Sand,
    TreeGrate,
    Brick,
    PoolTile,
}

impl Cell {
    /// Every cell in atlas order.
    pub(crate) const ALL: [Cell; 16] = [
        Cell::Paint,
        Cell::PaintYellow,
        Cell::Manhole,
        Cell::Drain,
        Cell::CarPaint,
        Cell::CarGlass,
        Cell::Solar,
        Cell::AcTop,
        Cell::Skylight,
        Cell::Bark,
        Cell::SheetMetal,
        Cell::Wood,
        Cell::Sand,
        Cell::TreeGrate,
        Cell::Brick,
        Cell::PoolTile,
    ];

    fn index(self) -> usize {
        Cell::ALL.iter().position(|c| *c == self).unwrap_or(0)
    }

    /// Column and row in the atlas.
    pub(crate) fn grid(self) -> (usize, usize) {
        let i = self.index();
        (i % 4, i / 4)
    }

    /// Atlas UV of the point at fraction `(fu, fv)` inside the cell (inset from the cell edge
    /// so bilinear filtering does not bleed into the neighbours).
    pub(crate) fn uv(self, fu: f32, fv: f32) -> Vec2 {
        let (cx, cy) = self.grid();
        let m = 0.012;
        let fu = m + fu.clamp(0.0, 1.0) * (1.0 - 2.0 * m);
        let fv = m + fv.clamp(0.0, 1.0) * (1.0 - 2.0 * m);
        Vec2::new((cx as f32 + fu) * 0.25, (cy as f32 + fv) * 0.25)
    }
}

/// What a mesh depicts; part of its name so users can filter (e.g. mask out cars or trees).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) enum Category {
    Road,
    Marking,
    Pavement,
    Ground,
    Kerb,
    Water,
    Bank,
    Bridge,
    Wall,
    Roof,
    RoofObject,
    Tree,
    Car,
    Furniture,
}

impl Category {
    /// Lower-case name.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Category::Road => "road",
            Category::Marking => "marking",
            Category::Pavement => "pavement",
            Category::Ground => "ground",
            Category::Kerb => "kerb",
            Category::Water => "water",
            Category::Bank => "bank",
            Category::Bridge => "bridge",
            Category::Wall => "wall",
            Category::Roof => "roof",
            Category::RoofObject => "roof_object",
            Category::Tree => "tree",
            Category::Car => "car",
            Category::Furniture => "furniture",
        }
    }

    /// Whether every triangle of this category faces up (+Y).
    #[cfg(test)]
    pub(crate) fn faces_up(self) -> bool {
        matches!(
            self,
            Category::Road
                | Category::Marking
                | Category::Pavement
                | Category::Ground
                | Category::Water
                | Category::Roof
        )
    }
}

/// Texture-coordinate mapping for tiled materials: `uv = R(angle) * p / tile + offset`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct UvXf {
    k: f32,
    c: f32,
    s: f32,
    off: Vec2,
}

impl UvXf {
    /// Rotation by `quarter` quarter turns (exact), texture repeat every `tile_m` metres.
    pub(crate) fn quarter(tile_m: f32, quarter: u32, off: Vec2) -> Self {
        let (c, s) = match quarter % 4 {
            0 => (1.0, 0.0),
            1 => (0.0, 1.0),
            2 => (-1.0, 0.0),
            _ => (0.0, -1.0),
        };
        Self { k: 1.0 / tile_m, c, s, off }
    }

    /// Rotation by `angle` radians.
    pub(crate) fn angle(tile_m: f32, angle: f32, off: Vec2) -> Self {
        let (s, c) = angle.sin_cos();
        Self { k: 1.0 / tile_m, c, s, off }
    }

    /// Texture coordinate of plan point `p`.
    pub(crate) fn apply(&self, p: Vec2) -> Vec2 {
        let q = p * self.k;
        Vec2::new(self.c * q.x - self.s * q.y, self.s * q.x + self.c * q.y) + self.off
    }
}

/// A triangle list under construction.
#[derive(Debug, Default)]
pub(crate) struct MeshBuilder {
    pos: Vec<Vec3>,
    nrm: Vec<Vec3>,
    uv: Vec<Vec2>,
    col: Vec<Vec4>,
    tri: Vec<[u32; 3]>,
}

impl MeshBuilder {
    /// Adds a vertex and returns its index.
    pub(crate) fn vert(&mut self, p: Vec3, n: Vec3, uv: Vec2, c: Vec4) -> u32 {
        let i = u32::try_from(self.pos.len()).unwrap_or(u32::MAX);
        self.pos.push(p);
        self.nrm.push(n);
        self.uv.push(uv);
        self.col.push(c);
        i
    }

    /// Adds triangle `(a, b, c)`, reversed if needed so that it is counter-clockwise seen
    /// from the side `facing` points to; degenerate triangles are dropped.
    pub(crate) fn tri(&mut self, a: u32, b: u32, c: u32, facing: Vec3) {
        let (pa, pb, pc) = (self.pos[a as usize], self.pos[b as usize], self.pos[c as usize]);
        let n = (pb - pa).cross(pc - pa);
        if n.length_squared() < 1e-12 {
            return;
        }
        if n.dot(facing) >= 0.0 {
            self.tri.push([a, b, c]);
        } else {
            self.tri.push([a, c, b]);
        }
    }

    /// Convex planar polygon with flat normal `normal` (unit), fan-triangulated.
    pub(crate) fn poly(&mut self, pts: &[Vec3], uvs: &[Vec2], normal: Vec3, cols: &[Vec4]) {
        if pts.len() < 3 || uvs.len() != pts.len() || cols.len() != pts.len() {
            return;
        }
        let base = self.vert(pts[0], normal, uvs[0], cols[0]);
        for i in 1..pts.len() {
            self.vert(pts[i], normal, uvs[i], cols[i]);
        }
        for i in 1..pts.len() as u32 - 1 {
            self.tri(base, base + i, base + i + 1, normal);
        }
    }

    /// Quad with a single colour (corners in order around the outline).
    pub(crate) fn quad(&mut self, pts: [Vec3; 4], uvs: [Vec2; 4], normal: Vec3, col: Vec4) {
        self.poly(&pts, &uvs, normal, &[col; 4]);
    }

    /// Quad whose normal is chosen to point away from `inside`.
    pub(crate) fn quad_out(&mut self, pts: [Vec3; 4], uvs: [Vec2; 4], inside: Vec3, col: Vec4) {
        let mut n = (pts[1] - pts[0]).cross(pts[2] - pts[0]);
        if n.length_squared() < 1e-12 {
            n = (pts[2] - pts[0]).cross(pts[3] - pts[0]);
        }
        let n = n.normalize_or_zero();
        let c = (pts[0] + pts[1] + pts[2] + pts[3]) * 0.25;
        let n = if n.dot(c - inside) < 0.0 { -n } else { n };
        self.quad(pts, uvs, n, col);
    }

    /// Triangle whose normal is chosen to point away from `inside`.
    pub(crate) fn tri_out(&mut self, pts: [Vec3; 3], uvs: [Vec2; 3], inside: Vec3, col: Vec4) {
        let n = (pts[1] - pts[0]).cross(pts[2] - pts[0]).normalize_or_zero();
        let c = (pts[0] + pts[1] + pts[2]) / 3.0;
        let n = if n.dot(c - inside) < 0.0 { -n } else { n };
        self.poly(&pts, &uvs, n, &[col; 3]);
    }

    /// Number of triangles so far.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.tri.len()
    }
}

/// Side of the square chunks meshes are grouped by, metres.
const CHUNK_M: f32 = 150.0;

/// Collects geometry into bins and turns them into scene meshes.
#[derive(Debug)]
pub(crate) struct SceneBuilder {
    half: f32,
    bins: BTreeMap<(Category, Mat, i32, i32), MeshBuilder>,
    /// How parked cars differ from the base city.
    pub(crate) car_changes: Option<crate::CarChanges>,
}

impl SceneBuilder {
    /// Builder for a city of half side `half` metres.
    pub(crate) fn new(half: f32, car_changes: Option<crate::CarChanges>) -> Self {
        Self { half, bins: BTreeMap::new(), car_changes }
    }

    /// The bin for geometry of `cat` with `mat` belonging to an object at plan point `at`.
    pub(crate) fn mesh(&mut self, cat: Category, mat: Mat, at: Vec2) -> &mut MeshBuilder {
        let cx = ((at.x + self.half) / CHUNK_M).floor() as i32;
        let cz = ((at.y + self.half) / CHUNK_M).floor() as i32;
        self.bins.entry((cat, mat, cx, cz)).or_default()
    }

    /// Total triangles so far.
    #[cfg(test)]
    pub(crate) fn triangles(&self) -> usize {
        self.bins.values().map(MeshBuilder::len).sum()
    }

    /// Appends every non-empty bin to `scene` in key order.
    pub(crate) fn finish(self, scene: &mut ref_scene::Scene) {
        for ((cat, mat, cx, cz), b) in self.bins {
            if b.tri.is_empty() {
                continue;
            }
            let mesh = ref_scene::Mesh {
                id: 0,
                name: format!("synth/{}/{}/chunk_{}_{}", cat.name(), mat.name(), cx, cz),
                material: mat as u32,
                positions: b.pos,
                normals: Some(b.nrm),
                uvs: Some(b.uv),
                colors: Some(b.col),
                triangles: b.tri,
            };
            scene.push_mesh(mesh);
        }
    }
}

/// Horizontal polygon at height `y` facing up, UVs from `uv`, colour per vertex from `col`.
pub(crate) fn flat(
    sb: &mut SceneBuilder,
    cat: Category,
    mat: Mat,
    poly: &[Vec2],
    y: f32,
    uv: impl Fn(Vec2) -> Vec2,
    col: impl Fn(Vec2) -> Vec4,
) {
    if poly.len() < 3 {
        return;
    }
    let at = crate::geom::centroid(poly);
    let pts: Vec<Vec3> = poly.iter().map(|p| Vec3::new(p.x, y, p.y)).collect();
    let uvs: Vec<Vec2> = poly.iter().map(|p| uv(*p)).collect();
    let cols: Vec<Vec4> = poly.iter().map(|p| col(*p)).collect();
    sb.mesh(cat, mat, at).poly(&pts, &uvs, Vec3::Y, &cols);
}

/// Vertical quad over plan edge `a -> b` from `y0` to `y1`, facing `outward` (horizontal).
/// UVs: `u` = distance along the edge plus `u0`, `v` = `-y`, both divided by `tile`.
pub(crate) fn wall(
    mb: &mut MeshBuilder,
    a: Vec2,
    b: Vec2,
    y0: f32,
    y1: f32,
    outward: Vec2,
    tile: f32,
    u0: f32,
    v0: f32,
    col: Vec4,
) {
    let len = a.distance(b);
    if len < 1e-4 || y1 - y0 < 1e-4 {
        return;
    }
    let n = Vec3::new(outward.x, 0.0, outward.y).normalize_or_zero();
    let k = 1.0 / tile;
    let pts = [Vec3::new(a.x, y0, a.y), Vec3::new(b.x, y0, b.y), Vec3::new(b.x, y1, b.y), Vec3::new(a.x, y1, a.y)];
    let uvs = [
        Vec2::new(u0 * k, v0 - y0 * k),
        Vec2::new((u0 + len) * k, v0 - y0 * k),
        Vec2::new((u0 + len) * k, v0 - y1 * k),
        Vec2::new(u0 * k, v0 - y1 * k),
    ];
    mb.quad(pts, uvs, n, col);
}

/// How a box face is textured.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Skin {
    /// The whole atlas cell stretched over the face.
    Cell(Cell),
    /// A tiled material in world units (`tile` metres, offset `u0`).
    Tiled { tile: f32, u0: f32 },
}

/// Axis-aligned box on plan rectangle `r` from `y0` to `y1`: top and four sides (no bottom).
pub(crate) fn cuboid(
    sb: &mut SceneBuilder,
    cat: Category,
    r: &Rect,
    y0: f32,
    y1: f32,
    top: (Mat, Skin),
    side: (Mat, Skin),
    col: Vec4,
) {
    let at = r.centre();
    let c = [Vec2::new(r.x0, r.z0), Vec2::new(r.x1, r.z0), Vec2::new(r.x1, r.z1), Vec2::new(r.x0, r.z1)];
    {
        let mb = sb.mesh(cat, top.0, at);
        let pts = c.map(|p| Vec3::new(p.x, y1, p.y));
        let uvs = match top.1 {
            Skin::Cell(cell) => [cell.uv(0.0, 0.0), cell.uv(1.0, 0.0), cell.uv(1.0, 1.0), cell.uv(0.0, 1.0)],
            Skin::Tiled { tile, u0 } => c.map(|p| Vec2::new(p.x / tile + u0, p.y / tile)),
        };
        mb.quad(pts, uvs, Vec3::Y, col);
    }
    let mb = sb.mesh(cat, side.0, at);
    let mut u = 0.0;
    for i in 0..4 {
        let a = c[i];
        let b = c[(i + 1) % 4];
        let mid = (a + b) * 0.5 - at;
        let out =
            if mid.x.abs() > mid.y.abs() { Vec2::new(mid.x.signum(), 0.0) } else { Vec2::new(0.0, mid.y.signum()) };
        match side.1 {
            Skin::Cell(cell) => {
                let pts = [
                    Vec3::new(a.x, y0, a.y),
                    Vec3::new(b.x, y0, b.y),
                    Vec3::new(b.x, y1, b.y),
                    Vec3::new(a.x, y1, a.y),
                ];
                let uvs = [cell.uv(0.0, 1.0), cell.uv(1.0, 1.0), cell.uv(1.0, 0.0), cell.uv(0.0, 0.0)];
                mb.quad(pts, uvs, Vec3::new(out.x, 0.0, out.y), col);
            }
            Skin::Tiled { tile, u0 } => {
                wall(mb, a, b, y0, y1, out, tile, u0 * tile + u, 0.0, col);
                u += a.distance(b);
            }
        }
    }
}

/// Linear RGB colour with alpha 1.
pub(crate) fn rgb(r: f32, g: f32, b: f32) -> Vec4 {
    Vec4::new(r, g, b, 1.0)
}
