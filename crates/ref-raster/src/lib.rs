//! A CPU software rasteriser that renders what a GPU would, exactly and deterministically.
//!
//! It knows triangles, textures and pinhole cameras (not file formats): a
//! [`ref_scene::Scene`] is prepared once into a [`RasterScene`] (meshes split into chunks for
//! frustum culling, textures with sRGB mip chains), then [`render`] or [`render_views`] draw
//! it from [`Camera`]s with a [`RasterConfig`] into [`Frame`]s: 8-bit sRGB colour, metric
//! depth along the optical axis, and mesh and material id buffers. [`render_lit`] and
//! [`render_views_lit`] add sunlight with cast shadows ([`SunLight`], per flight rather than
//! per dataset, so not part of the config) and optionally linear-light colour.
//!
//! # Stages
//! `geometry` (transform to clip space, reject, cull, per-vertex lighting) → `clip`
//! (homogeneous near/far and guard-band clipping) → `setup` (8-bit sub-pixel fixed point,
//! top-left edge functions, attribute planes) → `bin` (triangles per screen tile) →
//! `raster` (coverage, depth test, 2x2 quads) → `shade` (perspective-correct attributes,
//! trilinear/anisotropic texture lookups, alpha test; the sun and the shadow-map lookup in a
//! lit render) → `resolve` (linear average to sRGB). A lit render with shadows first runs the
//! same stages from the sun, depth only (`shadow`: fit a shadow camera to what the view sees,
//! draw, filter), then the view.
//!
//! # Determinism
//! Chunks are processed in parallel but their triangles are concatenated in scene order;
//! each tile is drawn by one thread in that order. No floating-point reduction depends on
//! scheduling, so frames are bit-identical for any number of threads.
//!
//! # Conventions
//! The camera frame is OpenCV's (x right, y down, z forward); pixel centres are at integer +
//! 0.5; depth is camera-frame z in metres (`0.0` = sky). Front faces are counter-clockwise
//! (glTF). See [`Camera`].
//!
//! ```
//! use glam::{DAffine3, DVec3};
//! use ref_raster::{Camera, RasterConfig, RasterScene, render};
//! use ref_scene::{Material, Mesh, Scene};
//! use glam::Vec3;
//!
//! let mut scene = Scene::default();
//! scene.materials.push(Material { unlit: true, ..Material::default() });
//! scene.meshes.push(Mesh {
//!     positions: vec![Vec3::new(-10.0, 0.0, -10.0), Vec3::new(10.0, 0.0, -10.0), Vec3::new(0.0, 0.0, 10.0)],
//!     triangles: vec![[0, 2, 1]],
//!     ..Mesh::default()
//! });
//! let prepared = RasterScene::new(&scene).unwrap();
//! // 50 m above the origin looking straight down, image top towards -z.
//! let pose = Camera::look_at(DVec3::new(0.0, 50.0, 0.0), DVec3::ZERO, DVec3::NEG_Z).unwrap();
//! let camera = Camera::from_fov(64, 48, 60.0, pose);
//! let frame = render(&prepared, &camera, &RasterConfig::default()).unwrap();
//! assert!((frame.depth_at(32, 24).unwrap() - 50.0).abs() < 1e-3);
//! ```

// The per-lane and per-sample loops index several fixed-size arrays in step, the form the
// vectoriser handles best; iterator rewrites would obscure that.
#![allow(clippy::needless_range_loop)]

mod bin;
mod camera;
mod clip;
pub mod color;
mod config;
mod error;
mod frame;
mod geometry;
mod light;
mod pipeline;
mod raster;
mod resolve;
mod scene;
mod setup;
mod shade;
mod shadow;
mod texture;

pub use camera::{Camera, MAX_IMAGE_SIDE};
pub use config::{AntiAliasing, CullMode, FilterPolicy, RasterConfig};
pub use error::RasterError;
pub use frame::{Frame, FrameStats};
pub use light::{Illumination, MAX_SHADOW_FILTER_PX, SHADOW_MAP_PX_RANGE, SunLight};
pub use pipeline::{may_see, render, render_lit, render_views, render_views_lit};
pub use scene::{CHUNK_TRIANGLES, ComposePart, RasterScene};
pub use texture::{MipTexture, SampleParams};
