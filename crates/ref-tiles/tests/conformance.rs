//! Cesium's 3D Tiles samples in `../shared/assets/3dtiles/` read as the specification says:
//! tile counts and instance counts against what the files themselves declare (decoded here
//! independently of the crate), bounds against the tile bounding volumes, placement against
//! `ref_import`. Skipped, saying so, without `../shared`; failing with `REF_REQUIRE_SHARED=1`.

use ref_tiles::{Aabb, ContentKind, OutputFrame, TilesError, TilesOptions, TilesReport, load_tileset};
use std::path::PathBuf;

fn sample(rel: &str) -> Option<PathBuf> {
    ref_testkit::asset(&format!("3dtiles/{rel}"))
}

fn finest() -> TilesOptions {
    TilesOptions { finest: true, ..TilesOptions::default() }
}

fn load(path: &std::path::Path, options: &TilesOptions) -> (ref_scene::Scene, TilesReport) {
    load_tileset(path, options).unwrap_or_else(|e| panic!("{e}"))
}

/// One line per tile, shown with `--nocapture`.
fn show(name: &str, report: &TilesReport) {
    println!(
        "{name}: {} tiles, {} visited, {} triangles, frame {:?}, origin {:?}",
        report.tiles.len(),
        report.tiles_visited,
        report.triangles,
        report.frame,
        report.origin
    );
    for t in &report.tiles {
        println!(
            "  {} level {} error {} m ({:.1} px) {:?} x{} {} triangles, {:?}",
            t.uri, t.level, t.geometric_error_m, t.sse_px, t.content, t.instances, t.triangles, t.warnings
        );
    }
}

fn aabb(b: ref_scene::Bounds) -> Aabb {
    Aabb { min: b.min.as_dvec3().to_array(), max: b.max.as_dvec3().to_array() }
}

/// Bounds of the meshes one tile added.
fn tile_mesh_bounds(scene: &ref_scene::Scene, t: &ref_tiles::TileReport) -> Option<Aabb> {
    let meshes = &scene.meshes[t.first_mesh as usize..(t.first_mesh + t.meshes) as usize];
    meshes.iter().filter_map(ref_scene::Mesh::bounds).reduce(|a, b| a.union(&b)).map(aabb)
}

/// Every tile's geometry lies in its own bounding volume, and the scene in the root's.
fn check_bounds(scene: &ref_scene::Scene, report: &TilesReport, tolerance: f64) {
    for t in &report.tiles {
        if let Some(b) = tile_mesh_bounds(scene, t) {
            assert!(t.bounds.contains(&b, tolerance), "{}: geometry {b:?} outside its volume {:?}", t.uri, t.bounds);
        }
    }
    let all = aabb(scene.bounds().unwrap_or_else(|| panic!("no triangles")));
    assert!(
        report.root_bounds.contains(&all, tolerance),
        "scene {all:?} outside the root volume {:?}",
        report.root_bounds
    );
}

/// `INSTANCES_LENGTH` as the i3dm's feature table JSON says, decoded here.
fn instances_length(path: &std::path::Path) -> u64 {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(&b[..4], b"i3dm");
    let ft_len = u32::from_le_bytes([b[12], b[13], b[14], b[15]]) as usize;
    let json: serde_json::Value =
        serde_json::from_slice(b[32..32 + ft_len].trim_ascii_end()).unwrap_or_else(|e| panic!("{e}"));
    json["INSTANCES_LENGTH"].as_u64().unwrap_or_else(|| panic!("no INSTANCES_LENGTH"))
}

#[test]
fn request_volume_reads_the_building_the_external_city_and_skips_the_point_cloud() {
    let Some(path) = sample("1.0/TilesetWithRequestVolume/tileset.json") else { return };
    for options in [finest(), TilesOptions::default()] {
        let (scene, report) = load(&path, &options);
        show("TilesetWithRequestVolume", &report);
        let uris: Vec<&str> = report.tiles.iter().map(|t| t.uri.as_str()).collect();
        assert_eq!(
            uris,
            ["city/ll.b3dm", "city/lr.b3dm", "city/ur.b3dm", "city/ul.b3dm", "building.b3dm", "points.pnts"]
        );
        assert_eq!(report.external_tilesets, 1);
        let levels: Vec<u32> = report.tiles.iter().map(|t| t.level).collect();
        // city tiles: root -> city tile -> external root -> child.
        assert_eq!(levels, [3, 3, 3, 3, 1, 1]);
        let kinds: Vec<ContentKind> = report.tiles.iter().map(|t| t.content).collect();
        assert_eq!(kinds[..5], [ContentKind::B3dm; 5]);
        let points = &report.tiles[5];
        assert_eq!((points.content, points.triangles, points.instances), (ContentKind::Pnts, 0, 0));
        assert!(points.warnings.iter().any(|w| w.contains("point cloud")), "{:?}", points.warnings);
        assert!(report.warnings.iter().any(|w| w.contains("points.pnts")));
        assert!(report.tiles[..5].iter().all(|t| t.triangles > 0 && t.instances == 1));
        assert_eq!(report.triangles, scene.triangle_count());

        // ECEF near Philadelphia: re-centred at the root region's footprint centre, ground level.
        assert_eq!(report.frame, OutputFrame::Enu);
        let origin = report.origin.unwrap_or_else(|| panic!("no origin"));
        let lon = (-1.3197209591796106f64 + -1.3196390408203893) / 2.0;
        let lat = (0.6988424218f64 + 0.6989055782) / 2.0;
        assert!((origin.lon_deg - lon.to_degrees()).abs() < 1e-9 && (origin.lat_deg - lat.to_degrees()).abs() < 1e-9);
        assert!(origin.height_m.abs() < 1e-6);
        let ecef = glam::DVec3::from_array(origin.ecef_m);
        assert!((ecef.length() - 6.37e6).abs() < 2e4, "{ecef}");
        // Poses turn back: the output origin is that ECEF point, the output's +y the
        // ellipsoid normal there (up), its +x east.
        let tileset_from_output = glam::DMat4::from_cols_array(&report.output_from_tileset).inverse();
        assert!((tileset_from_output.transform_point3(glam::DVec3::ZERO) - ecef).length() < 1e-6);
        let up = ref_tiles::ecef_from_geodetic(lon, lat, 1.0) - ref_tiles::ecef_from_geodetic(lon, lat, 0.0);
        assert!((tileset_from_output.transform_vector3(glam::DVec3::Y) - up).length() < 1e-9);
        assert!(
            (tileset_from_output.transform_vector3(glam::DVec3::X) - glam::DVec3::new(-lon.sin(), lon.cos(), 0.0))
                .length()
                < 1e-12
        );
        // Local frame: the city is a few hundred metres across, heights 0..67 m (y up).
        let b = report.root_bounds;
        assert!(b.max_extent() < 1000.0 && b.min[1] > -1.0 && b.max[1] < 70.0, "{b:?}");
        // Buildings stand on the ground: y (up) from about 0.
        let s = scene.bounds().unwrap_or_else(|| panic!("empty"));
        assert!(s.min.y > -1.0 && s.min.y < 2.0 && s.max.y > 5.0, "{s:?}");
        // Tolerance 0.5 m: the b3dm vertices are f32 relative to RTC centres (mm), but the
        // sample's building bounding box is tight to 3 decimals and regions are sampled.
        check_bounds(&scene, &report, 0.5);
    }
    // Seen from far, the ADD root (no content) is not refined: nothing to load.
    let far = TilesOptions { distance_m: 1.0e5, ..TilesOptions::default() };
    assert!(matches!(load_tileset(&path, &far), Err(TilesError::NothingSelected { .. })));
}

#[test]
fn tree_billboards_place_every_instance_upright() {
    let Some(path) = sample("1.0/TilesetWithTreeBillboards/tileset.json") else { return };
    let dir = path.parent().unwrap_or_else(|| panic!("no folder"));
    let n = instances_length(&dir.join("tree.i3dm"));
    assert_eq!(n, 25);

    // Close (or finest): the REPLACE root gives way to the 3D trees.
    let (scene, report) = load(&path, &finest());
    show("TilesetWithTreeBillboards (finest)", &report);
    assert_eq!(report.tiles.len(), 1);
    let t = &report.tiles[0];
    assert_eq!((t.uri.as_str(), t.content, t.instances as u64), ("tree.i3dm", ContentKind::I3dm, n));
    // One tree model, n copies.
    let bytes = std::fs::read(dir.join("tree.i3dm")).unwrap_or_else(|e| panic!("{e}"));
    let glb_at = 32 + 72 + 304 + 88; // header + the tables this file declares
    let model =
        ref_import::import_gltf_bytes(&dir.join("tree.i3dm"), &bytes[glb_at..]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.triangles, model.triangle_count() * n as usize);
    assert_eq!(t.meshes as usize, model.meshes.len() * n as usize);
    // Each instance upright: EAST_NORTH_UP stands the Y-up tree on the ellipsoid, so its
    // height (16.5 m in the model) is along the output's y.
    let per = model.meshes.len();
    let model_height = model.bounds().map(|b| b.size().y).unwrap_or_default();
    for i in 0..n as usize {
        let b = scene.meshes[i * per..(i + 1) * per]
            .iter()
            .filter_map(ref_scene::Mesh::bounds)
            .reduce(|a, b| a.union(&b))
            .unwrap_or_else(|| panic!("instance {i} has no triangles"));
        // 0.5 %: the ENU frame at each tree differs from the one at the origin by its
        // position on the globe (tens of metres: 1e-5 rad).
        assert!(
            (b.size().y - model_height).abs() < model_height * 0.005,
            "instance {i}: {:?} vs {model_height}",
            b.size()
        );
        assert!(b.size().x < model_height / 2.0 && b.size().z < model_height / 2.0, "instance {i}: {:?}", b.size());
    }
    check_bounds(&scene, &report, 0.5);

    // From far, the billboards (a custom shader glTF) are drawn instead.
    let far = TilesOptions { distance_m: 1000.0, ..TilesOptions::default() };
    let (scene, report) = load(&path, &far);
    show("TilesetWithTreeBillboards (1000 m)", &report);
    assert_eq!(report.tiles.len(), 1);
    let t = &report.tiles[0];
    assert_eq!((t.uri.as_str(), t.instances as u64, t.level), ("tree_billboard.i3dm", n, 0));
    assert!(t.warnings.iter().any(|w| w.contains("KHR_techniques_webgl")), "{:?}", t.warnings);
    assert!(scene.materials.iter().any(|m| m.base_color_texture.is_some()), "the billboard texture is kept");
    // 3 m: the billboard is a 16 x 25 m quad centred on each instance (its shader turns it to
    // the camera), so as static geometry it reaches 2.7 m below and above the region's 0..20 m.
    check_bounds(&scene, &report, 3.0);
}

/// `(tiles, contents)` available in one `.subtree` file, decoded here from the binary format.
fn decode_subtree(path: &std::path::Path) -> (u64, u64) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(&b[..4], b"subt");
    let json_len = u64::from_le_bytes(b[8..16].try_into().unwrap_or_default()) as usize;
    let json: serde_json::Value =
        serde_json::from_slice(b[24..24 + json_len].trim_ascii_end()).unwrap_or_else(|e| panic!("{e}"));
    let bin = &b[24 + json_len..];
    let count = |a: &serde_json::Value, bits: usize| -> u64 {
        if let Some(c) = a["constant"].as_u64() {
            return c * bits as u64;
        }
        let view = &json["bufferViews"][a["bitstream"].as_u64().unwrap_or_default() as usize];
        let off = view["byteOffset"].as_u64().unwrap_or_default() as usize;
        (0..bits).filter(|i| bin[off + i / 8] >> (i % 8) & 1 == 1).count() as u64
    };
    // 3 levels of a quadtree: 1 + 4 + 16 tiles.
    (count(&json["tileAvailability"], 21), count(&json["contentAvailability"][0], 21))
}

#[test]
fn sparse_implicit_quadtree_matches_its_subtree_availability() {
    let Some(path) = sample("1.1/SparseImplicitQuadtree/tileset.json") else { return };
    let dir = path.parent().unwrap_or_else(|| panic!("no folder"));
    let mut tiles = 0;
    let mut contents = 0;
    let mut files = 0;
    for e in std::fs::read_dir(dir.join("subtrees")).unwrap_or_else(|e| panic!("{e}")) {
        let (t, c) = decode_subtree(&e.unwrap_or_else(|e| panic!("{e}")).path());
        tiles += t;
        contents += c;
        files += 1;
    }
    // Child subtree roots are tiles of their own subtree only, so the sums count each tile once.
    assert_eq!((tiles, contents, files), (63, 32, 9));

    for options in [finest(), TilesOptions { distance_m: 40.0, ..TilesOptions::default() }] {
        let (scene, report) = load(&path, &options);
        show("SparseImplicitQuadtree", &report);
        assert_eq!(report.tiles.len() as u64, contents);
        assert_eq!(report.tiles_visited as u64, tiles);
        assert_eq!(report.subtrees, files);
        assert_eq!(report.frame, OutputFrame::Tileset);
        assert!(report.origin.is_none());
        for t in &report.tiles {
            let c = t.implicit.unwrap_or_else(|| panic!("{}: not implicit", t.uri));
            assert_eq!((t.level, c.level, t.geometric_error_m), (5, 5, 1.0), "{}", t.uri);
            assert_eq!(t.uri, format!("content/content_5__{}_{}.glb", c.x, c.y));
            assert!(t.triangles > 0 && t.content == ContentKind::Glb);
        }
        // Each tile's piece of the unit square lies in its subdivided box (1e-5: f32 vertices).
        check_bounds(&scene, &report, 1e-5);
        // The unit square, Z-up, turned Y-up: x in [0, 1], z in [-1, 0].
        let b = report.root_bounds;
        assert_eq!((b.min, b.max), ([0.0, 0.0, -1.0], [1.0, 0.0125, 0.0]));
    }
    // At 110 m the error of level 3 (32 / 8 = 4 m) is 14.5 px: no further refinement, and
    // levels 0..3 (7 tiles of the root subtree + 8 child subtree roots) have no content. (At
    // 100 m it would be 16.0000001 px, just above the limit: the default focal length is a
    // hair over 400 px.)
    let far = TilesOptions { distance_m: 110.0, ..TilesOptions::default() };
    match load_tileset(&path, &far) {
        Err(TilesError::NothingSelected { visited, .. }) => assert_eq!(visited, 15),
        other => panic!("expected nothing selected, got {:?}", other.map(|(_, r)| r.tiles.len())),
    }
}

#[test]
fn multiple_contents_load_both_contents_of_one_tile() {
    let Some(path) = sample("1.1/MultipleContents/tileset.json") else { return };
    assert!(ref_tiles::is_tileset(&path) && ref_tiles::is_tileset(path.parent().unwrap_or(&path)));
    assert!(!ref_tiles::is_tileset(&path.with_file_name("planeTriangles.glb")));
    let (scene, report) = load(&path, &TilesOptions::default());
    show("MultipleContents", &report);
    let uris: Vec<&str> = report.tiles.iter().map(|t| t.uri.as_str()).collect();
    assert_eq!(uris, ["planeTriangles.glb", "planePoints.glb"]);
    assert!(report.tiles.iter().all(|t| t.level == 0 && t.content == ContentKind::Glb && t.instances == 1));
    assert!(report.tiles[0].triangles > 0);
    // The point representation has no triangles: the importer skips its points, saying so.
    assert_eq!(report.tiles[1].triangles, 0);
    assert!(!report.tiles[1].warnings.is_empty());
    check_bounds(&scene, &report, 1e-5);

    // No tile transform: the glb comes out exactly as ref_import reads it (Y-up both).
    let direct = ref_import::load(&path.with_file_name("planeTriangles.glb"), &ref_import::ImportOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let t = &report.tiles[0];
    let ours = &scene.meshes[t.first_mesh as usize..(t.first_mesh + t.meshes) as usize];
    assert_eq!(ours.len(), direct.meshes.len());
    for (a, b) in ours.iter().zip(&direct.meshes) {
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.triangles, b.triangles);
    }
}
