//! The node hierarchy: local TRS/matrix transforms, world transforms, and the node instances
//! of the default scene in a fixed (depth-first, child order) sequence.

use crate::ImportError;
use glam::{Mat4, Quat, Vec3};
use gltf::json;
use std::path::Path;

/// The local transform of a node (`matrix`, else `T * R * S`).
pub fn local_matrix(node: &json::scene::Node) -> Mat4 {
    if let Some(m) = node.matrix {
        return Mat4::from_cols_array(&m);
    }
    let t = node.translation.map_or(Vec3::ZERO, Vec3::from_array);
    let r = node.rotation.map_or(Quat::IDENTITY, |q| Quat::from_array(q.0).normalize());
    let s = node.scale.map_or(Vec3::ONE, Vec3::from_array);
    Mat4::from_scale_rotation_translation(s, r, t)
}

/// World transforms of every node and the nodes of the displayed scene.
#[derive(Debug)]
pub struct Hierarchy {
    /// `world_from_node` for every node.
    pub world_from_node: Vec<Mat4>,
    /// Nodes of the displayed scene, depth first in child order.
    pub scene_nodes: Vec<usize>,
}

pub fn build(path: &Path, root: &json::Root) -> Result<Hierarchy, ImportError> {
    let n = root.nodes.len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for (i, node) in root.nodes.iter().enumerate() {
        let m = local_matrix(node);
        if !m.is_finite() {
            return Err(ImportError::invalid(path, format!("nodes[{i}]"), "transform has non-finite values"));
        }
        for (k, child) in node.children.iter().flatten().enumerate() {
            let c = child.value();
            if c >= n {
                return Err(ImportError::invalid(
                    path,
                    format!("nodes[{i}].children[{k}]"),
                    format!("node {c} does not exist ({n} defined)"),
                ));
            }
            if let Some(p) = parent[c] {
                return Err(ImportError::invalid(
                    path,
                    format!("nodes[{i}].children[{k}]"),
                    format!("node {c} already has parent {p} (a node may have one parent)"),
                ));
            }
            parent[c] = Some(i);
        }
    }
    let mut world: Vec<Option<Mat4>> = vec![None; n];
    let mut stack: Vec<(usize, Mat4)> =
        (0..n).rev().filter(|&i| parent[i].is_none()).map(|i| (i, Mat4::IDENTITY)).collect();
    while let Some((i, parent_world)) = stack.pop() {
        let w = parent_world * local_matrix(&root.nodes[i]);
        world[i] = Some(w);
        for child in root.nodes[i].children.iter().flatten().rev() {
            stack.push((child.value(), w));
        }
    }
    let world_from_node = world
        .into_iter()
        .enumerate()
        .map(|(i, w)| {
            w.ok_or_else(|| {
                ImportError::invalid(path, format!("nodes[{i}]"), "is part of a cycle in the node hierarchy")
            })
        })
        .collect::<Result<Vec<_>, _>>()?;

    let roots: Vec<usize> = if root.scenes.is_empty() {
        (0..n).filter(|&i| parent[i].is_none()).collect()
    } else {
        let s = root.scene.map_or(0, |s| s.value());
        let scene = root.scenes.get(s).ok_or_else(|| {
            ImportError::invalid(path, "scene", format!("scene {s} does not exist ({} defined)", root.scenes.len()))
        })?;
        let mut roots = Vec::new();
        for (k, node) in scene.nodes.iter().enumerate() {
            let i = node.value();
            if i >= n {
                return Err(ImportError::invalid(
                    path,
                    format!("scenes[{s}].nodes[{k}]"),
                    format!("node {i} does not exist ({n} defined)"),
                ));
            }
            roots.push(i);
        }
        roots
    };
    let mut scene_nodes = Vec::new();
    let mut seen = vec![false; n];
    let mut stack: Vec<usize> = roots.into_iter().rev().collect();
    while let Some(i) = stack.pop() {
        if std::mem::replace(&mut seen[i], true) {
            continue; // listed twice as a scene root
        }
        scene_nodes.push(i);
        for child in root.nodes[i].children.iter().flatten().rev() {
            stack.push(child.value());
        }
    }
    Ok(Hierarchy { world_from_node, scene_nodes })
}
