//! Mesh primitives to world-space [`Mesh`]es: attribute decoding, morph targets at their
//! default weights, skins in their rest pose, node transforms, and triangle assembly for
//! triangle lists, strips and fans (points and lines are skipped with a warning).

use super::accessor::Accessors;
use super::materials::Materials;
use super::nodes::Hierarchy;
use crate::ImportError;
use glam::{Mat3, Mat4, Vec2, Vec3, Vec4};
use gltf::json::{self, accessor::Type, mesh::Mode, mesh::Semantic, validation::Checked};
use ref_scene::{Mesh, Warning, WarningKind};

/// Everything primitive conversion reads.
pub struct Context<'a> {
    pub acc: Accessors<'a>,
    /// `KHR_mesh_quantization` is used: POSITION and NORMAL may have integer components.
    pub quantized: bool,
    pub materials: &'a Materials,
    pub hierarchy: &'a Hierarchy,
}

/// Meshes and warnings of one node.
pub struct NodeOutput {
    pub meshes: Vec<Mesh>,
    pub warnings: Vec<Warning>,
    pub degenerate: usize,
}

fn vec3s(flat: Vec<f32>) -> Vec<Vec3> {
    flat.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect()
}

impl Context<'_> {
    fn root(&self) -> &json::Root {
        self.acc.root
    }

    fn attribute(&self, p: &json::mesh::Primitive, s: Semantic) -> Option<usize> {
        p.attributes.get(&Checked::Valid(s)).map(|i| i.value())
    }

    fn read_vec3(&self, index: usize, element: &str, count: usize) -> Result<Vec<Vec3>, ImportError> {
        let (flat, _) = self.acc.read_f32(index, element, &[Type::Vec3])?;
        let v = vec3s(flat);
        self.check_count(element, v.len(), count)?;
        Ok(v)
    }

    fn check_count(&self, element: &str, got: usize, want: usize) -> Result<(), ImportError> {
        if got == want {
            Ok(())
        } else {
            Err(ImportError::invalid(self.acc.path, element, format!("has {got} elements, but POSITION has {want}")))
        }
    }

    /// Converts every primitive of the mesh on node `node`.
    pub fn node(&self, node: usize) -> Result<NodeOutput, ImportError> {
        let mut out = NodeOutput { meshes: Vec::new(), warnings: Vec::new(), degenerate: 0 };
        let n = &self.root().nodes[node];
        let Some(mesh_index) = n.mesh.map(|m| m.value()) else { return Ok(out) };
        let mesh = self.root().meshes.get(mesh_index).ok_or_else(|| {
            ImportError::invalid(
                self.acc.path,
                format!("nodes[{node}].mesh"),
                format!("mesh {mesh_index} does not exist"),
            )
        })?;
        let node_name = n.name.clone().unwrap_or_else(|| format!("node {node}"));
        let mesh_name = mesh.name.clone().unwrap_or_else(|| format!("mesh {mesh_index}"));
        let skin = match n.skin {
            Some(s) => Some(self.joint_matrices(node, s.value())?),
            None => None,
        };
        if skin.is_some() {
            out.warnings.push(Warning {
                kind: WarningKind::SkinRestPose,
                message: format!("skinned mesh '{mesh_name}' on node '{node_name}' is placed in its rest pose (animations are not applied)"),
            });
        }
        let weights = n.weights.as_ref().or(mesh.weights.as_ref());
        for (pi, p) in mesh.primitives.iter().enumerate() {
            let element = format!("meshes[{mesh_index}].primitives[{pi}]");
            let name = format!("{node_name} / {mesh_name} / primitive {pi}");
            let mode = match p.mode {
                Checked::Valid(m) => m,
                Checked::Invalid => {
                    return Err(ImportError::invalid(
                        self.acc.path,
                        format!("{element}.mode"),
                        "invalid primitive mode",
                    ));
                }
            };
            if matches!(mode, Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip) {
                out.warnings.push(Warning {
                    kind: WarningKind::SkippedPrimitive,
                    message: format!("skipped {mode:?} primitive '{name}' (only triangles are rendered)"),
                });
                continue;
            }
            let Some(pos_index) = self.attribute(p, Semantic::Positions) else {
                out.warnings.push(Warning {
                    kind: WarningKind::DroppedGeometry,
                    message: format!("skipped primitive '{name}': it has no POSITION attribute"),
                });
                continue;
            };
            if !self.quantized {
                self.acc.require_float(pos_index, &format!("{element}.attributes.POSITION"))?;
                if let Some(n) = self.attribute(p, Semantic::Normals) {
                    self.acc.require_float(n, &format!("{element}.attributes.NORMAL"))?;
                }
            }
            let mut positions =
                vec3s(self.acc.read_f32(pos_index, &format!("{element}.attributes.POSITION"), &[Type::Vec3])?.0);
            let count = positions.len();
            if let Some((v, p)) = positions.iter().enumerate().find(|(_, p)| !p.is_finite()) {
                return Err(ImportError::invalid(
                    self.acc.path,
                    format!("{element}.attributes.POSITION"),
                    format!("vertex {v} has a non-finite position {:?}", p.to_array()),
                ));
            }
            let mut normals = match self.attribute(p, Semantic::Normals) {
                Some(i) => Some(self.read_vec3(i, &format!("{element}.attributes.NORMAL"), count)?),
                None => None,
            };
            if let Some(targets) = p.targets.as_ref().filter(|t| !t.is_empty()) {
                for (ti, target) in targets.iter().enumerate() {
                    let w = weights.and_then(|w| w.get(ti)).copied().unwrap_or(0.0);
                    if w == 0.0 {
                        continue;
                    }
                    if let Some(i) = target.positions {
                        let d = self.read_vec3(i.value(), &format!("{element}.targets[{ti}].POSITION"), count)?;
                        positions.iter_mut().zip(d).for_each(|(p, d)| *p += w * d);
                    }
                    if let (Some(i), Some(normals)) = (target.normals, normals.as_mut()) {
                        let d = self.read_vec3(i.value(), &format!("{element}.targets[{ti}].NORMAL"), count)?;
                        normals.iter_mut().zip(d).for_each(|(n, d)| *n += w * d);
                    }
                }
                out.warnings.push(Warning {
                    kind: WarningKind::MorphDefaultWeights,
                    message: format!(
                        "primitive '{name}' has {} morph targets; placed with its default weights {:?}",
                        targets.len(),
                        weights.map(|w| w.as_slice()).unwrap_or(&[])
                    ),
                });
            }
            let material = match p.material {
                Some(m) if m.value() < self.materials.materials.len() - 1 => m.value() as u32,
                Some(m) => {
                    return Err(ImportError::invalid(
                        self.acc.path,
                        format!("{element}.material"),
                        format!(
                            "material {} does not exist ({} defined)",
                            m.value(),
                            self.materials.materials.len() - 1
                        ),
                    ));
                }
                None => self.materials.default_material(),
            };
            let texture_ref = self.materials.materials[material as usize].base_color_texture.as_ref();
            let uvs = match texture_ref {
                None => None,
                Some(t) => match self.attribute(p, Semantic::TexCoords(t.tex_coord)) {
                    Some(i) => {
                        let el = format!("{element}.attributes.TEXCOORD_{}", t.tex_coord);
                        let (flat, _) = self.acc.read_f32(i, &el, &[Type::Vec2])?;
                        let uv: Vec<Vec2> = match &t.transform {
                            Some(tt) => flat.chunks_exact(2).map(|c| tt.apply(Vec2::new(c[0], c[1]))).collect(),
                            None => flat.chunks_exact(2).map(|c| Vec2::new(c[0], c[1])).collect(),
                        };
                        self.check_count(&el, uv.len(), count)?;
                        Some(uv)
                    }
                    None => {
                        out.warnings.push(Warning {
                            kind: WarningKind::MaterialFallback,
                            message: format!(
                                "primitive '{name}' has no TEXCOORD_{} for its base colour texture; drawn with the base colour factor only",
                                t.tex_coord
                            ),
                        });
                        None
                    }
                },
            };
            let colors = match self.attribute(p, Semantic::Colors(0)) {
                Some(i) => {
                    let el = format!("{element}.attributes.COLOR_0");
                    let (flat, nc) = self.acc.read_f32(i, &el, &[Type::Vec3, Type::Vec4])?;
                    let c: Vec<Vec4> = flat
                        .chunks_exact(nc)
                        .map(|c| Vec4::new(c[0], c[1], c[2], if nc == 4 { c[3] } else { 1.0 }))
                        .collect();
                    self.check_count(&el, c.len(), count)?;
                    Some(c)
                }
                None => None,
            };

            // Place in the world.
            let mut flip = false;
            if let Some(joints) = &skin {
                self.skin_vertices(p, &element, joints, count, &mut positions, normals.as_mut())?;
            } else {
                let world = self.hierarchy.world_from_node[node];
                let normal_from_local = Mat3::from_mat4(world).inverse().transpose();
                flip = Mat3::from_mat4(world).determinant() < 0.0;
                positions.iter_mut().for_each(|p| *p = world.transform_point3(*p));
                if let Some(normals) = normals.as_mut() {
                    normals.iter_mut().for_each(|n| *n = (normal_from_local * *n).normalize_or_zero());
                }
            }

            let indices = match p.indices {
                Some(i) => {
                    let el = format!("{element}.indices");
                    let (idx, _) = self.acc.read_u32(i.value(), &el, &[Type::Scalar])?;
                    if let Some((at, &bad)) = idx.iter().enumerate().find(|(_, v)| **v as usize >= count) {
                        return Err(ImportError::invalid(
                            self.acc.path,
                            el,
                            format!("index {bad} at position {at} is out of range for {count} vertices"),
                        ));
                    }
                    idx
                }
                None => (0..count as u32).collect(),
            };
            let (triangles, degenerate) = assemble(mode, &indices, flip);
            out.degenerate += degenerate;
            if triangles.is_empty() {
                continue; // only index-degenerate triangles (counted above)
            }
            out.meshes.push(Mesh { id: 0, name, material, positions, normals, uvs, colors, triangles });
        }
        Ok(out)
    }

    /// `world_from_joint * inverse_bind` for every joint of skin `s`.
    fn joint_matrices(&self, node: usize, s: usize) -> Result<Vec<Mat4>, ImportError> {
        let skin = self.root().skins.get(s).ok_or_else(|| {
            ImportError::invalid(self.acc.path, format!("nodes[{node}].skin"), format!("skin {s} does not exist"))
        })?;
        let ibm = match skin.inverse_bind_matrices {
            Some(i) => {
                let el = format!("skins[{s}].inverseBindMatrices");
                let (flat, _) = self.acc.read_f32(i.value(), &el, &[Type::Mat4])?;
                let m: Vec<Mat4> = flat.chunks_exact(16).map(Mat4::from_cols_slice).collect();
                if m.len() < skin.joints.len() {
                    return Err(ImportError::invalid(
                        self.acc.path,
                        el,
                        format!("has {} matrices for {} joints", m.len(), skin.joints.len()),
                    ));
                }
                m
            }
            None => vec![Mat4::IDENTITY; skin.joints.len()],
        };
        skin.joints
            .iter()
            .enumerate()
            .map(|(k, j)| {
                self.hierarchy.world_from_node.get(j.value()).map(|w| *w * ibm[k]).ok_or_else(|| {
                    ImportError::invalid(
                        self.acc.path,
                        format!("skins[{s}].joints[{k}]"),
                        format!("node {} does not exist", j.value()),
                    )
                })
            })
            .collect()
    }

    /// Linear blend skinning with the joints at their static (rest) transforms.
    fn skin_vertices(
        &self,
        p: &json::mesh::Primitive,
        element: &str,
        joints: &[Mat4],
        count: usize,
        positions: &mut [Vec3],
        normals: Option<&mut Vec<Vec3>>,
    ) -> Result<(), ImportError> {
        let (Some(ji), Some(wi)) = (self.attribute(p, Semantic::Joints(0)), self.attribute(p, Semantic::Weights(0)))
        else {
            return Err(ImportError::invalid(self.acc.path, element, "is skinned but lacks JOINTS_0 or WEIGHTS_0"));
        };
        let jel = format!("{element}.attributes.JOINTS_0");
        let (j, _) = self.acc.read_u32(ji, &jel, &[Type::Vec4])?;
        let (w, _) = self.acc.read_f32(wi, &format!("{element}.attributes.WEIGHTS_0"), &[Type::Vec4])?;
        self.check_count(&jel, j.len() / 4, count)?;
        self.check_count(&format!("{element}.attributes.WEIGHTS_0"), w.len() / 4, count)?;
        let mut blended = Vec::with_capacity(count);
        for v in 0..count {
            let mut m = Mat4::ZERO;
            for k in 0..4 {
                let joint = j[v * 4 + k] as usize;
                let weight = w[v * 4 + k];
                if weight != 0.0 {
                    let jm = joints.get(joint).ok_or_else(|| {
                        ImportError::invalid(
                            self.acc.path,
                            &jel,
                            format!("vertex {v} uses joint {joint}, the skin has {}", joints.len()),
                        )
                    })?;
                    m += *jm * weight;
                }
            }
            blended.push(m);
        }
        for (p, m) in positions.iter_mut().zip(&blended) {
            *p = m.transform_point3(*p);
        }
        if let Some(normals) = normals {
            for (n, m) in normals.iter_mut().zip(&blended) {
                *n = (Mat3::from_mat4(*m).inverse().transpose() * *n).normalize_or_zero();
            }
        }
        Ok(())
    }
}

/// Triangles from a primitive's index sequence (glTF 2.0, 3.7.2.1); drops index-degenerate
/// triangles (strip stitching) and returns how many. `flip` reverses the winding (mirroring
/// node transforms).
pub fn assemble(mode: Mode, idx: &[u32], flip: bool) -> (Vec<[u32; 3]>, usize) {
    let n = idx.len();
    let raw: Vec<[u32; 3]> = match mode {
        Mode::Triangles => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        Mode::TriangleStrip if n >= 3 => (0..n - 2).map(|i| [idx[i], idx[i + 1 + i % 2], idx[i + 2 - i % 2]]).collect(),
        Mode::TriangleFan if n >= 3 => (0..n - 2).map(|i| [idx[i + 1], idx[i + 2], idx[0]]).collect(),
        _ => Vec::new(),
    };
    let before = raw.len();
    let tris: Vec<[u32; 3]> = raw
        .into_iter()
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .map(|t| if flip { [t[0], t[2], t[1]] } else { t })
        .collect();
    let dropped = before - tris.len();
    (tris, dropped)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strip_and_fan_follow_the_spec() {
        let (s, _) = assemble(Mode::TriangleStrip, &[0, 1, 2, 3, 4], false);
        assert_eq!(s, vec![[0, 1, 2], [1, 3, 2], [2, 3, 4]]);
        let (f, _) = assemble(Mode::TriangleFan, &[0, 1, 2, 3], false);
        assert_eq!(f, vec![[1, 2, 0], [2, 3, 0]]);
        let (t, _) = assemble(Mode::Triangles, &[0, 1, 2, 2, 1, 3, 9], true);
        assert_eq!(t, vec![[0, 2, 1], [2, 3, 1]]);
    }

    #[test]
    fn degenerate_triangles_are_counted() {
        let (s, d) = assemble(Mode::TriangleStrip, &[0, 1, 2, 2, 3, 4], false);
        assert_eq!(s.len(), 2);
        assert_eq!(d, 2);
    }
}
