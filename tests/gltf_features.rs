//! glTF features checked on small files built here, each against the same content written
//! the plain way: quantized attributes (KHR_mesh_quantization), sparse accessors, a second
//! texture coordinate set, vertex colours, embedded base64 buffers, node hierarchies with
//! TRS and matrix transforms, and mirroring transforms.

use base64::Engine as _;
use glam::{Mat4, Quat, Vec2, Vec3, Vec4};
use ref_import::{ImportOptions, import_gltf_bytes};
use ref_scene::Scene;
use serde_json::{Value, json};
use std::path::Path;

fn components(ty: &str) -> usize {
    match ty {
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" => 4,
        _ => 1,
    }
}

/// Builds glTF JSON with one embedded buffer from typed parts.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    fn view(&mut self, bytes: &[u8], stride: Option<usize>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(s) = stride {
            v["byteStride"] = json!(s);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    fn accessor(&mut self, a: Value) -> usize {
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn f32s(&mut self, data: &[f32], ty: &str, minmax: bool) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|f| f.to_le_bytes()).collect();
        let view = self.view(&bytes, None);
        let n = components(ty);
        let mut a = json!({"bufferView": view, "componentType": 5126, "count": data.len() / n, "type": ty});
        if minmax {
            let col = |k: usize| data.iter().skip(k).step_by(n).copied();
            a["min"] = json!((0..n).map(|k| col(k).fold(f32::INFINITY, f32::min)).collect::<Vec<_>>());
            a["max"] = json!((0..n).map(|k| col(k).fold(f32::NEG_INFINITY, f32::max)).collect::<Vec<_>>());
        }
        self.accessor(a)
    }

    fn u16s(&mut self, data: &[u16], ty: &str, component: u32, normalized: bool) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, None);
        let n = components(ty);
        self.accessor(json!({"bufferView": view, "componentType": component, "count": data.len() / n, "type": ty, "normalized": normalized}))
    }

    fn finish(self, mut doc: Value) -> Vec<u8> {
        let data = base64::engine::general_purpose::STANDARD.encode(&self.bin);
        doc["asset"] = json!({"version": "2.0"});
        doc["buffers"] =
            json!([{"byteLength": self.bin.len(), "uri": format!("data:application/octet-stream;base64,{data}")}]);
        doc["bufferViews"] = Value::Array(self.views);
        doc["accessors"] = Value::Array(self.accessors);
        serde_json::to_vec(&doc).unwrap_or_default()
    }
}

fn import(bytes: &[u8]) -> Scene {
    import_gltf_bytes(Path::new("memory.gltf"), bytes).unwrap_or_else(|e| panic!("{e}"))
}

const QUAD: [[f32; 3]; 4] = [[-1.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 0.0, -1.0]];
const QUAD_UV: [[f32; 2]; 4] = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];

fn one_mesh_doc(attributes: Value, indices: usize, extra: Value) -> Value {
    let mut doc = json!({
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": attributes, "indices": indices}]}]
    });
    if let Value::Object(map) = extra {
        if map.contains_key("materials") {
            doc["meshes"][0]["primitives"][0]["material"] = json!(0);
        }
        for (k, v) in map {
            doc[k] = v;
        }
    }
    doc
}

#[test]
fn quantized_attributes_match_float_attributes() {
    // Float reference.
    let mut f = Builder::default();
    let pos = f.f32s(&QUAD.concat(), "VEC3", true);
    let nrm = f.f32s(&[0.0, 1.0, 0.0].repeat(4), "VEC3", false);
    let uv = f.f32s(&QUAD_UV.concat(), "VEC2", false);
    let idx = f.u16s(&[0, 1, 2, 0, 2, 3], "SCALAR", 5123, false);
    let float = import(&f.finish(one_mesh_doc(
        json!({"POSITION": pos, "NORMAL": nrm, "TEXCOORD_0": uv}),
        idx,
        json!({
            "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
            "textures": [{"source": 0}],
            "images": [{"uri": PNG_1X1}]
        }),
    )));

    // Quantized: SHORT normalized positions scaled back by the node, BYTE normalized normals,
    // UNSIGNED_SHORT normalized UVs.
    let mut q = Builder::default();
    let qpos: Vec<u16> = QUAD.concat().iter().map(|&c| ((c * 32767.0).round() as i16) as u16).collect();
    let bytes: Vec<u8> = qpos.iter().flat_map(|v| v.to_le_bytes()).chain([0u8; 0]).collect();
    // VEC3 of SHORT is 6 bytes; KHR_mesh_quantization requires 4-byte aligned strides, so pad to 8.
    let mut strided = Vec::new();
    for v in bytes.chunks_exact(6) {
        strided.extend_from_slice(v);
        strided.extend([0, 0]);
    }
    let view = q.view(&strided, Some(8));
    let pos = q
        .accessor(json!({"bufferView": view, "componentType": 5122, "normalized": true, "count": 4, "type": "VEC3",
        "min": [-32767, 0, -32767], "max": [32767, 0, 32767]}));
    let mut nb = Vec::new();
    for _ in 0..4 {
        nb.extend([0u8, 127, 0, 0]);
    }
    let view = q.view(&nb, Some(4));
    let nrm =
        q.accessor(json!({"bufferView": view, "componentType": 5120, "normalized": true, "count": 4, "type": "VEC3"}));
    let quv: Vec<u16> = QUAD_UV.concat().iter().map(|&c| (c * 65535.0) as u16).collect();
    let uv = q.u16s(&quv, "VEC2", 5123, true);
    let idx = q.u16s(&[0, 1, 2, 0, 2, 3], "SCALAR", 5123, false);
    let quant = import(&q.finish(one_mesh_doc(
        json!({"POSITION": pos, "NORMAL": nrm, "TEXCOORD_0": uv}),
        idx,
        json!({
            "extensionsUsed": ["KHR_mesh_quantization"],
            "extensionsRequired": ["KHR_mesh_quantization"],
            "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
            "textures": [{"source": 0}],
            "images": [{"uri": PNG_1X1}]
        }),
    )));
    let (a, b) = (&float.meshes[0], &quant.meshes[0]);
    for (p, r) in a.positions.iter().zip(&b.positions) {
        assert!(p.distance(*r) < 1e-6, "{p} vs {r}");
    }
    for (n, m) in a.normals.iter().flatten().zip(b.normals.iter().flatten()) {
        assert!(n.distance(*m) < 1e-6, "{n} vs {m}");
    }
    assert!(a.uvs.is_some() && b.uvs.is_some() && a.normals.is_some() && b.normals.is_some());
    for (u, v) in a.uvs.iter().flatten().zip(b.uvs.iter().flatten()) {
        assert!(u.distance(*v) < 1e-6, "{u} vs {v}");
    }
    assert_eq!(a.triangles, b.triangles);
}

/// A 1x1 white PNG.
const PNG_1X1: &str = "data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAIAAACQd1PeAAAADElEQVR4nGP4//8/AAX+Av4N70a4AAAAAElFTkSuQmCC";

#[test]
fn sparse_accessor_overrides_base_values() {
    let mut b = Builder::default();
    let pos = b.f32s(&QUAD.concat(), "VEC3", true);
    let idx = b.u16s(&[0, 1, 2, 0, 2, 3], "SCALAR", 5123, false);
    // Sparse over the base positions: vertex 2 moves up by 5; sparse over nothing (no
    // bufferView): zeros with vertex 1 set.
    let si = b.view(&[2u8, 0, 0, 0], None);
    let sv = b.view(&[1.0f32, 5.0, -1.0].iter().flat_map(|f| f.to_le_bytes()).collect::<Vec<_>>(), None);
    let base_view = b.accessors[pos]["bufferView"].clone();
    let sparse = b.accessor(json!({"bufferView": base_view, "componentType": 5126, "count": 4, "type": "VEC3",
        "min": [-1, 0, -1], "max": [1, 5, 1],
        "sparse": {"count": 1, "indices": {"bufferView": si, "componentType": 5121}, "values": {"bufferView": sv}}}));
    let scene = import(&b.finish(one_mesh_doc(json!({"POSITION": sparse}), idx, json!({}))));
    let p = &scene.meshes[0].positions;
    assert_eq!(p[0], Vec3::from_array(QUAD[0]));
    assert_eq!(p[2], Vec3::new(1.0, 5.0, -1.0));
    assert_eq!(p[3], Vec3::from_array(QUAD[3]));
}

#[test]
fn second_texture_coordinate_set_and_vertex_colours() {
    let mut b = Builder::default();
    let pos = b.f32s(&QUAD.concat(), "VEC3", true);
    let uv0 = b.f32s(&[0.0; 8], "VEC2", false);
    let uv1 = b.f32s(&QUAD_UV.concat(), "VEC2", false);
    let col = b.u16s(&[65535, 0, 0, 0, 65535, 0, 0, 0, 65535, 32768, 32768, 32768], "VEC3", 5123, true);
    let idx = b.u16s(&[0, 1, 2, 0, 2, 3], "SCALAR", 5123, false);
    let scene = import(&b.finish(one_mesh_doc(
        json!({"POSITION": pos, "TEXCOORD_0": uv0, "TEXCOORD_1": uv1, "COLOR_0": col}),
        idx,
        json!({
            "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0, "texCoord": 1}}}],
            "textures": [{"source": 0}],
            "images": [{"uri": PNG_1X1}]
        }),
    )));
    let m = &scene.meshes[0];
    let uvs: Vec<Vec2> = QUAD_UV.iter().map(|u| Vec2::from_array(*u)).collect();
    assert_eq!(m.uvs.as_deref(), Some(&uvs[..]), "TEXCOORD_1 must feed the texture that asks for it");
    let c = m.colors.as_ref().unwrap_or_else(|| panic!("no colours"));
    assert_eq!(c[0], Vec4::new(1.0, 0.0, 0.0, 1.0));
    assert!((c[3].x - 32768.0 / 65535.0).abs() < 1e-7 && c[3].w == 1.0);
    assert_eq!(scene.materials[0].base_color_texture.as_ref().map(|t| t.tex_coord), Some(1));
    assert_eq!(scene.images[0].rgba(0, 0), Some([255, 255, 255, 255]));
}

#[test]
fn node_hierarchy_composes_trs_and_matrices_and_mirrors_flip_winding() {
    let mut b = Builder::default();
    let pos = b.f32s(&QUAD.concat(), "VEC3", true);
    let idx = b.u16s(&[0, 1, 2, 0, 2, 3], "SCALAR", 5123, false);
    let r = Quat::from_rotation_y(0.7);
    let child = Mat4::from_scale_rotation_translation(
        Vec3::new(2.0, 1.0, 0.5),
        Quat::from_rotation_x(0.3),
        Vec3::new(0.0, 4.0, 0.0),
    );
    let doc = json!({
        "scene": 0, "scenes": [{"nodes": [0, 2]}],
        "nodes": [
            {"translation": [10.0, 0.0, 0.0], "rotation": r.to_array(), "children": [1]},
            {"matrix": child.to_cols_array(), "mesh": 0, "name": "child"},
            {"scale": [-1.0, 1.0, 1.0], "mesh": 0, "name": "mirror"}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}]
    });
    let scene = import(&b.finish(doc));
    assert_eq!(scene.meshes.len(), 2);
    let world = Mat4::from_rotation_translation(r, Vec3::new(10.0, 0.0, 0.0)) * child;
    let m = &scene.meshes[0];
    assert!(m.name.starts_with("child"));
    for (p, q) in m.positions.iter().zip(QUAD) {
        assert!(p.distance(world.transform_point3(Vec3::from_array(q))) < 1e-5);
    }
    // Mirrored copy: same faces, reversed index order so they still face up.
    let mirror = &scene.meshes[1];
    for t in &mirror.triangles {
        let [a, b2, c] = t.map(|i| mirror.positions[i as usize]);
        assert!((b2 - a).cross(c - a).y > 0.0, "mirrored triangle {t:?} faces down");
    }
    let _ = ImportOptions::default();
}
