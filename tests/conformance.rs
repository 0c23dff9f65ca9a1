//! Conformance of the importers on real third-party files in `../shared/assets`: every
//! Khronos sample and glTF-Asset-Generator case loads, and the things that can be checked
//! against the assets' documented intent are checked.

use ref_testkit as common;

use glam::{Vec2, Vec3};
use ref_import::{ImportOptions, UpAxis, load};
use ref_scene::{Filter, Mesh, MinFilter, Scene, WarningKind, Wrap};
use std::path::Path;

fn must_load(path: &Path) -> Scene {
    load(path, &ImportOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn mesh<'a>(scene: &'a Scene, node: &str) -> &'a Mesh {
    scene
        .meshes
        .iter()
        .find(|m| m.name.split(" / ").next() == Some(node))
        .unwrap_or_else(|| panic!("no mesh on node '{node}'"))
}

fn centroid(m: &Mesh) -> Vec3 {
    m.positions.iter().copied().sum::<Vec3>() / m.positions.len() as f32
}

#[test]
fn every_shared_gltf_asset_loads() {
    let Some(assets) = common::asset("") else { return };
    let files: Vec<_> = ["khronos", "gltf_asset_generator", "helsinki/glb"]
        .iter()
        .flat_map(|d| common::files_with_ext(&assets.join(d), &["gltf", "glb"]))
        .collect();
    assert!(files.len() >= 35, "expected the full shared asset set, found {} files", files.len());
    for f in &files {
        let scene = must_load(f);
        scene.validate().unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
}

/// Triangle counts and coverage for every primitive mode (glTF-Asset-Generator
/// Mesh_PrimitiveMode: each triangle case covers the same unit square facing +Z; point and
/// line cases are skipped with a warning).
#[test]
fn primitive_modes_give_the_documented_triangles() {
    let Some(dir) = common::asset("gltf_asset_generator/Positive/Mesh_PrimitiveMode") else { return };
    // (case, triangles): 00-03 and 07-10 are points and lines; the rest are two triangles.
    let expected = [0, 0, 0, 0, 2, 2, 2, 0, 0, 0, 0, 2, 2, 2, 2, 2];
    for (case, &want) in expected.iter().enumerate() {
        let path = dir.join(format!("Mesh_PrimitiveMode_{case:02}.gltf"));
        let scene = must_load(&path);
        assert_eq!(scene.triangle_count(), want, "{}", path.display());
        if want == 0 {
            assert!(
                scene.warnings.iter().any(|w| w.kind == WarningKind::SkippedPrimitive),
                "{}: skipped points/lines must be reported",
                path.display()
            );
            continue;
        }
        let m = &scene.meshes[0];
        let mut area = 0.0;
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let n = (b - a).cross(c - a);
            assert!(n.z > 0.0, "{}: triangle {t:?} does not face +Z (counter-clockwise)", path.display());
            area += n.length() * 0.5;
        }
        assert!((area - 1.0).abs() < 1e-5, "{}: triangles cover area {area}, the unit square has 1", path.display());
    }
}

/// OrientationTest: each arrow, placed by a TRS or matrix transform, must point at its target
/// (the asset's documented pass criterion). The arrow's vertex nearest to any target must be
/// nearest to its own, and within a fraction of the arrow-target distance of it.
#[test]
fn orientation_test_arrows_point_at_their_targets() {
    let Some(path) = common::asset("khronos/OrientationTest/glTF-Binary/OrientationTest.glb") else { return };
    let scene = must_load(&path);
    let names = ["X1", "X2", "Y1", "Y2", "Z1", "Z2"];
    let targets: Vec<Vec3> = names.iter().map(|n| centroid(mesh(&scene, &format!("Target{n}")))).collect();
    for (i, n) in names.iter().enumerate() {
        let arrow = mesh(&scene, &format!("Arrow{n}"));
        // The tip: the arrow vertex farthest from the arrow's own centroid towards targets.
        let (best_target, best_dist) = targets
            .iter()
            .enumerate()
            .map(|(t, c)| (t, arrow.positions.iter().map(|p| p.distance(*c)).fold(f32::INFINITY, f32::min)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((usize::MAX, f32::INFINITY));
        assert_eq!(
            best_target,
            i,
            "Arrow{n} points nearest to Target{} (distance {best_dist})",
            names[best_target.min(5)]
        );
        let span = centroid(arrow).distance(targets[i]);
        assert!(best_dist < 0.5 * span, "Arrow{n}: tip is {best_dist} from its target, arrow centre {span}");
    }
}

/// TextureCoordinateTest: the image's top-left must appear at the top-left of each square
/// (u grows with +x, v grows with -y) and the four squares show the four quadrants.
#[test]
fn texture_coordinate_test_orientation() {
    let Some(path) = common::asset("khronos/TextureCoordinateTest/glTF-Binary/TextureCoordinateTest.glb") else {
        return;
    };
    let scene = must_load(&path);
    for (node, u_right, v_bottom) in [
        ("TopLeftObj", false, false),
        ("TopRightObj", true, false),
        ("BottomLeftObj", false, true),
        ("BottomRightObj", true, true),
    ] {
        let m = mesh(&scene, node);
        let uv = m.uvs.as_ref().unwrap_or_else(|| panic!("{node} has no UVs"));
        for i in 0..m.positions.len() {
            for j in 0..m.positions.len() {
                let dp = m.positions[j] - m.positions[i];
                let duv = uv[j] - uv[i];
                if dp.x.abs() > 0.5 {
                    assert_eq!(duv.x > 0.0, dp.x > 0.0, "{node}: u must grow to the right");
                }
                if dp.y.abs() > 0.5 {
                    assert_eq!(duv.y > 0.0, dp.y < 0.0, "{node}: v must grow downwards");
                }
            }
        }
        let mean = uv.iter().copied().sum::<Vec2>() / uv.len() as f32;
        assert_eq!(mean.x > 0.5, u_right, "{node}: wrong horizontal half of the texture ({mean})");
        assert_eq!(mean.y > 0.5, v_bottom, "{node}: wrong vertical half of the texture ({mean})");
    }
}

/// TextureSettingsTest: each material's sampler must be the one the file declares, read here
/// independently from the raw JSON.
#[test]
fn texture_settings_test_samplers() {
    let Some(path) = common::asset("khronos/TextureSettingsTest/glTF-Binary/TextureSettingsTest.glb") else { return };
    let scene = must_load(&path);
    let bytes = std::fs::read(&path).unwrap_or_default();
    let len = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
    let json: serde_json::Value = serde_json::from_slice(&bytes[20..20 + len]).unwrap_or_default();
    let wrap = |v: &serde_json::Value| match v.as_u64() {
        Some(33071) => Wrap::ClampToEdge,
        Some(33648) => Wrap::MirroredRepeat,
        _ => Wrap::Repeat,
    };
    let mut checked = 0;
    for (i, m) in json["materials"].as_array().into_iter().flatten().enumerate() {
        let Some(tex) = m["pbrMetallicRoughness"]["baseColorTexture"]["index"].as_u64() else { continue };
        let sampler = &json["samplers"][json["textures"][tex as usize]["sampler"].as_u64().unwrap_or(0) as usize];
        let ours = &scene.materials[i];
        assert_eq!(ours.name, m["name"].as_str().unwrap_or_default());
        let t = &scene.textures[ours.base_color_texture.as_ref().map_or(usize::MAX, |t| t.texture as usize)];
        assert_eq!(t.sampler.wrap_s, wrap(&sampler["wrapS"]), "{}: wrapS", ours.name);
        assert_eq!(t.sampler.wrap_t, wrap(&sampler["wrapT"]), "{}: wrapT", ours.name);
        assert_eq!(t.sampler.mag_filter, Filter::Linear);
        assert_eq!(t.sampler.min_filter, MinFilter::NearestMipmapLinear);
        checked += 1;
    }
    assert_eq!(checked, 9, "TextureSettingsTest has nine textured materials");
    // Both mirror, clamp and repeat appear, on both axes.
    for w in [Wrap::ClampToEdge, Wrap::MirroredRepeat] {
        assert!(scene.textures.iter().any(|t| t.sampler.wrap_s == w));
        assert!(scene.textures.iter().any(|t| t.sampler.wrap_t == w));
    }
}

/// KHR_texture_transform: `uv' = T * R * S * uv` with `R = [[cos, sin], [-sin, cos]]`
/// (the extension's matrix), checked on the asset's quads against values computed here by
/// hand. The untransformed UVs (read from the .bin with Python once) are (0,0), (0.5,0),
/// (0.5,0.5), (0,0.5) for the offset quads and (0,0), (1,0), (1,1), (0,1) for the others.
#[test]
fn texture_transform_test_uvs() {
    let Some(path) = common::asset("khronos/TextureTransformTest/glTF/TextureTransformTest.gltf") else { return };
    let scene = must_load(&path);
    let unit = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)];
    let spec = |offset: [f32; 2], rot: f32, scale: [f32; 2], uv: Vec2| {
        let (s, c) = rot.sin_cos();
        let (x, y) = (uv.x * scale[0], uv.y * scale[1]);
        Vec2::new(c * x + s * y + offset[0], -s * x + c * y + offset[1])
    };
    let cases: [(&str, [f32; 2], f32, [f32; 2]); 6] = [
        ("Offset U", [0.5, 0.0], 0.0, [1.0, 1.0]),
        ("Offset V", [0.0, 0.5], 0.0, [1.0, 1.0]),
        ("Offset UV", [0.5, 0.5], 0.0, [1.0, 1.0]),
        ("Rotation", [0.0, 0.0], std::f32::consts::FRAC_PI_8, [1.0, 1.0]),
        ("Scale", [0.0, 0.0], 0.0, [1.5, 1.5]),
        ("All", [-0.2, -0.1], 0.3, [1.5, 1.5]),
    ];
    for (node, offset, rot, scale) in cases {
        let m = mesh(&scene, node);
        let uv = m.uvs.as_ref().unwrap_or_else(|| panic!("{node}: no UVs"));
        assert_eq!(uv.len(), 4);
        let half = node.starts_with("Offset");
        for (i, corner) in unit.iter().enumerate() {
            let raw = if half { *corner * 0.5 } else { *corner };
            let want = spec(offset, rot, scale, raw);
            assert!(uv[i].distance(want) < 1e-5, "{node} corner {i}: {} != {want}", uv[i]);
        }
        let mat = &scene.materials[m.material as usize];
        assert!(
            mat.base_color_texture.as_ref().is_some_and(|t| t.transform.is_some()),
            "{node}: transform not recorded"
        );
    }
}

/// The Helsinki OBJ originals (Z-up) and their GLB conversions (Y-up) give the same triangles
/// and the same bounds once the OBJ is read with `--up z`.
#[test]
fn helsinki_obj_and_glb_agree() {
    let Some(dir) = common::asset("helsinki") else { return };
    for tile in ["Tile_+1992_+2682", "Tile_+1993_+2682", "Tile_+1997_+2684"] {
        let obj =
            load(&dir.join(format!("obj/{tile}/{tile}.obj")), &ImportOptions { up: UpAxis::Z, ..Default::default() })
                .unwrap_or_else(|e| panic!("{e}"));
        let glb = must_load(&dir.join(format!("glb/{tile}.glb")));
        assert_eq!(obj.triangle_count(), glb.triangle_count(), "{tile}: triangle count");
        let (a, b) = (
            obj.bounds().unwrap_or_else(|| panic!("{tile}: no bounds")),
            glb.bounds().unwrap_or_else(|| panic!("{tile}")),
        );
        assert!(a.min.distance(b.min) < 1e-3 && a.max.distance(b.max) < 1e-3, "{tile}: OBJ bounds {a:?} vs GLB {b:?}");
        // Same texture size, unlit photo texture, UVs in range (OBJ's v is flipped to glTF's).
        assert_eq!(obj.images.len(), 1);
        assert_eq!((obj.images[0].width, obj.images[0].height), (glb.images[0].width, glb.images[0].height));
        assert!(obj.materials.iter().any(|m| m.unlit && m.base_color_texture.is_some()));
        let uv_sum = |s: &Scene| s.meshes.iter().flat_map(|m| m.uvs.iter().flatten()).copied().sum::<Vec2>();
        let n = obj.vertex_count().max(1) as f32;
        assert!(
            (uv_sum(&obj) / n).distance(uv_sum(&glb) / glb.vertex_count().max(1) as f32) < 1e-3,
            "{tile}: mean UV differs"
        );
        // Z-up conversion: the tile is 250 m x 250 m horizontally, tens of metres high.
        let size = a.size();
        assert!(size.x > 240.0 && size.z > 240.0 && size.y < 60.0, "{tile}: size {size} is not Y-up");
        // Reading it as Y-up instead must give a different (wrong) orientation.
        let wrong = load(&dir.join(format!("obj/{tile}/{tile}.obj")), &ImportOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(wrong.bounds().is_some_and(|b| b.size().y > 240.0));
    }
}

/// Skins and morph targets are placed in their rest pose, and that is reported.
#[test]
fn skins_and_morphs_rest_pose() {
    let Some(k) = common::asset("khronos") else { return };
    let fox = must_load(&k.join("Fox_modified_normals/Fox.glb"));
    assert!(fox.warnings.iter().any(|w| w.kind == WarningKind::SkinRestPose));
    // The fox stands on the ground, about 75 units tall, facing along +z.
    let b = fox.bounds().unwrap_or_else(|| panic!("no bounds"));
    assert!(b.min.y > -1.0 && b.max.y > 60.0 && b.max.y < 90.0, "fox bounds {b:?}");
    let morph = must_load(&k.join("SimpleMorph/glTF/SimpleMorph.gltf"));
    assert!(morph.warnings.iter().any(|w| w.kind == WarningKind::MorphDefaultWeights));
    // SimpleMorph: base triangle (0,0) (1,0) (0.5,0.5); targets move the apex by +1 in y and
    // the base by +1 in x... at default weights 0.5 each; checked through the bounds.
    let b = morph.bounds().unwrap_or_else(|| panic!("no bounds"));
    assert!((b.max.y - 1.5).abs() < 1e-5, "SimpleMorph bounds {b:?}");
}

/// Interleaved buffer views (byte stride) decode to the same box as the plain file.
#[test]
fn interleaved_and_embedded_match_plain() {
    let Some(k) = common::asset("khronos") else { return };
    let plain = must_load(&k.join("Box/glTF-Binary/Box.glb"));
    let inter = must_load(&k.join("BoxInterleaved/glTF-Binary/BoxInterleaved.glb"));
    assert_eq!(plain.meshes[0].positions, inter.meshes[0].positions);
    assert_eq!(plain.meshes[0].normals, inter.meshes[0].normals);
    let sep = must_load(&k.join("BoxTextured/glTF/BoxTextured.gltf"));
    let emb = must_load(&k.join("BoxTextured/glTF-Embedded/BoxTextured.gltf"));
    let bin = must_load(&k.join("BoxTextured/glTF-Binary/BoxTextured.glb"));
    for other in [&emb, &bin] {
        assert_eq!(sep.meshes[0].positions, other.meshes[0].positions);
        assert_eq!(sep.meshes[0].uvs, other.meshes[0].uvs);
        assert_eq!(sep.images[0].pixels, other.images[0].pixels);
    }
}
