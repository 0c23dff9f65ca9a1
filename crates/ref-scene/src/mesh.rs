//! World-space triangle meshes.

use crate::SceneError;
use glam::{Vec2, Vec3, Vec4};

/// Axis-aligned box in metres.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Bounds {
    /// Smallest corner.
    pub min: Vec3,
    /// Largest corner.
    pub max: Vec3,
}

impl Bounds {
    /// The smallest box holding both.
    pub fn union(&self, other: &Bounds) -> Bounds {
        Bounds { min: self.min.min(other.min), max: self.max.max(other.max) }
    }

    /// Edge lengths.
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }

    /// Centre point.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// The box around a set of points; `None` for none.
    pub fn from_points(points: impl IntoIterator<Item = Vec3>) -> Option<Bounds> {
        points.into_iter().fold(None, |acc, p| match acc {
            None => Some(Bounds { min: p, max: p }),
            Some(b) => Some(Bounds { min: b.min.min(p), max: b.max.max(p) }),
        })
    }
}

/// One drawable: a triangle list with one material, vertices in world space.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Position in [`crate::Scene::meshes`]; written to the renderer's id buffer.
    pub id: u32,
    /// Name for messages, e.g. `node 'Roof' / mesh 'roof' / primitive 0`.
    pub name: String,
    /// Index into [`crate::Scene::materials`].
    pub material: u32,
    /// World-space positions in metres.
    pub positions: Vec<Vec3>,
    /// World-space unit normals, when the source had them.
    pub normals: Option<Vec<Vec3>>,
    /// Texture coordinates for the material's base colour texture, texture transform applied.
    pub uvs: Option<Vec<Vec2>>,
    /// Linear RGBA vertex colours (`COLOR_0`), when present.
    pub colors: Option<Vec<Vec4>>,
    /// Counter-clockwise triangles indexing the vertex arrays.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// Bounds of the vertices the triangles use; `None` when there are no triangles.
    pub fn bounds(&self) -> Option<Bounds> {
        if self.triangles.is_empty() {
            return None;
        }
        let mut used = vec![false; self.positions.len()];
        for t in &self.triangles {
            for &i in t {
                if let Some(u) = used.get_mut(i as usize) {
                    *u = true;
                }
            }
        }
        Bounds::from_points(self.positions.iter().zip(&used).filter(|(_, u)| **u).map(|(p, _)| *p))
    }

    /// Bytes held by the arrays.
    pub fn memory_bytes(&self) -> usize {
        array_bytes(
            self.positions.len(),
            [self.normals.is_some(), self.uvs.is_some(), self.colors.is_some()],
            self.triangles.len(),
        )
    }

    /// Checks attribute lengths, indices and finiteness.
    pub fn validate(&self) -> Result<(), SceneError> {
        let n = self.positions.len();
        let lens = [
            ("normals", self.normals.as_ref().map(Vec::len)),
            ("uvs", self.uvs.as_ref().map(Vec::len)),
            ("colors", self.colors.as_ref().map(Vec::len)),
        ];
        for (attribute, len) in lens {
            if let Some(len) = len
                && len != n
            {
                return Err(SceneError::AttributeLength {
                    mesh: self.id,
                    name: self.name.clone(),
                    attribute,
                    len,
                    vertices: n,
                });
            }
        }
        for (vertex, p) in self.positions.iter().enumerate() {
            if !p.is_finite() {
                return Err(SceneError::NonFinite {
                    mesh: self.id,
                    name: self.name.clone(),
                    vertex,
                    value: p.to_array(),
                });
            }
        }
        for (triangle, t) in self.triangles.iter().enumerate() {
            for &index in t {
                if index as usize >= n {
                    return Err(SceneError::IndexOutOfRange {
                        mesh: self.id,
                        name: self.name.clone(),
                        triangle,
                        index,
                        vertices: n,
                    });
                }
            }
        }
        Ok(())
    }
}

/// Bytes of a mesh's arrays: `vertices` positions, the normals, UVs and colours present
/// (`[normals, uvs, colors]`) and `triangles` index triples, as [`Mesh`] stores them.
pub fn array_bytes(vertices: usize, [normals, uvs, colors]: [bool; 3], triangles: usize) -> usize {
    vertices * (12 + usize::from(normals) * 12 + usize::from(uvs) * 8 + usize::from(colors) * 16) + triangles * 12
}
