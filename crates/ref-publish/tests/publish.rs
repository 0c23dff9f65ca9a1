//! Publishing a tiny rendered dataset: archive, exports, verification, damage.

use ref_dataset_format::Dataset;
use ref_publish::archive::{verify_archive, write_archive};
use ref_publish::card::{SourceInfo, dataset_card};
use ref_testkit::fixture as common;
use ref_testkit::python::{python_with, run_helper};
use std::path::Path;

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"))
}

fn dataset(dir: &Path) -> Dataset {
    common::tiny_dataset(dir);
    let ds = Dataset::open(dir).unwrap_or_else(|e| panic!("{e}"));
    ds.verify().unwrap_or_else(|e| panic!("{e}"));
    ds
}

fn err<T, E: std::fmt::Display>(r: Result<T, E>) -> String {
    r.err().map(|e| e.to_string()).unwrap_or_else(|| panic!("expected an error"))
}

#[test]
fn the_dataset_opens_with_its_views_and_a_card() {
    let dir = tmp();
    let ds = dataset(dir.path());
    let brown = ds.trajectory("brown").unwrap_or_else(|| panic!("no brown"));
    assert_eq!(brown.views.len(), 240);
    assert_eq!(brown.views[9].camera, "cam1_yaw15");
    assert_eq!(ds.query_pairs().len(), 1);
    let card = dataset_card(&ds, &SourceInfo::default(), &[("Results: test".into(), "| a |\n| - |\n".into())]);
    for want in [
        "## Source scene",
        "NOT STATED (pass --licence",
        "| brown | reference | 30 |",
        "0, 15, 30, 45, 60, 75, 90, 180",
        "4 queries of `yellow`",
        "within +-2",
        "## Results: test",
    ] {
        assert!(card.contains(want), "card lacks '{want}':\n{card}");
    }
}

#[test]
fn archive_is_deterministic_verifies_and_names_damage() {
    let dir = tmp();
    let ds = dataset(&dir.path().join("tiny"));
    let card = dataset_card(&ds, &SourceInfo::default(), &[]);
    let (a, b) = (dir.path().join("a.tar.zst"), dir.path().join("b.tar.zst"));
    let r = write_archive(&ds, &card, None, &a, 3).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.files, ds.manifest.files.len() + 3, "card, sums, manifest and every file");
    write_archive(&ds, &card, None, &b, 3).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(std::fs::read(&a).unwrap_or_default(), std::fs::read(&b).unwrap_or_default(), "byte-identical");
    let s = verify_archive(&a).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((s.name.as_str(), s.files), ("tiny", r.files));

    // Truncated: named as such.
    let bytes = std::fs::read(&a).unwrap_or_default();
    let cut = dir.path().join("cut.tar.zst");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap_or_else(|e| panic!("{e}"));
    let e = err(verify_archive(&cut));
    assert!(e.contains("truncated or corrupt") || e.contains("missing"), "{e}");

    // Bytes appended after the zstd stream, or data after the tar's end inside it.
    let appended = dir.path().join("appended.tar.zst");
    std::fs::write(&appended, [bytes.as_slice(), b"trailing garbage"].concat()).unwrap_or_else(|e| panic!("{e}"));
    let e = err(verify_archive(&appended));
    assert!(e.contains("appended.tar.zst") && e.contains("after the end of the archive"), "{e}");
    let mut inner = zstd::stream::decode_all(bytes.as_slice()).unwrap_or_else(|e| panic!("{e}"));
    inner.extend_from_slice(b"more data after the two zero blocks");
    let padded = dir.path().join("padded.tar.zst");
    std::fs::write(&padded, zstd::stream::encode_all(inner.as_slice(), 3).unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"));
    let e = err(verify_archive(&padded));
    assert!(e.contains("after the end of the archive"), "{e}");

    // An altered image inside the archive: rebuild the tar with one file changed.
    let dec = zstd::stream::decode_all(bytes.as_slice()).unwrap_or_else(|e| panic!("{e}"));
    let mut out = tar::Builder::new(Vec::new());
    let mut archive = tar::Archive::new(dec.as_slice());
    for entry in archive.entries().unwrap_or_else(|e| panic!("{e}")) {
        let mut entry = entry.unwrap_or_else(|e| panic!("{e}"));
        let path = entry.path().unwrap_or_else(|e| panic!("{e}")).into_owned();
        let mut data = Vec::new();
        std::io::Read::read_to_end(&mut entry, &mut data).unwrap_or_else(|e| panic!("{e}"));
        if path.ends_with("brown/cam2_yaw30/00003.png") {
            data[100] ^= 0xff;
        }
        if path.ends_with("brown/cam4_yaw60/00005.png") {
            continue; // missing
        }
        let mut h = entry.header().clone();
        out.append_data(&mut h, &path, data.as_slice()).unwrap_or_else(|e| panic!("{e}"));
    }
    let tarred = out.into_inner().unwrap_or_else(|e| panic!("{e}"));
    let edited = dir.path().join("edited.tar.zst");
    std::fs::write(&edited, zstd::stream::encode_all(tarred.as_slice(), 3).unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"));
    let e = err(verify_archive(&edited));
    assert!(e.contains("1 missing: brown/cam4_yaw60/00005.png"), "{e}");
    assert!(e.contains("1 altered") && e.contains("brown/cam2_yaw30/00003.png"), "{e}");
}

#[test]
fn a_damaged_dataset_refuses_to_publish_and_names_the_files() {
    let dir = tmp();
    let ds = dataset(dir.path());
    std::fs::write(dir.path().join("brown/cam0_yaw0/00002.png"), b"edited").unwrap_or_else(|e| panic!("{e}"));
    std::fs::remove_file(dir.path().join("brown/depth/cam7_yaw180/00004.depth.png")).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(dir.path().join("brown/cam0_yaw0/stray.png"), b"x").unwrap_or_else(|e| panic!("{e}"));
    let e = err(ds.verify());
    assert!(e.contains("1 missing: brown/depth/cam7_yaw180/00004.depth.png"), "{e}");
    assert!(e.contains("1 altered") && e.contains("brown/cam0_yaw0/00002.png"), "{e}");
    assert!(e.contains("1 not in the manifest: brown/cam0_yaw0/stray.png"), "{e}");
}

#[test]
fn colmap_and_pairs_exports() {
    let dir = tmp();
    let ds = dataset(&dir.path().join("ds"));
    let out = dir.path().join("colmap");
    ref_publish::export::export_colmap(&ds, &[], true, &out).unwrap_or_else(|e| panic!("{e}"));
    let rigs = std::fs::read_to_string(out.join("rigs.txt")).unwrap_or_default();
    let rig_lines: Vec<&str> = rigs.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(rig_lines.len(), 2, "one rig per trajectory: {rigs}");
    assert!(rig_lines[0].starts_with("1 8 CAMERA 1 CAMERA 2 1 "), "{rigs}");
    assert_eq!(rig_lines[1], "2 1 CAMERA 9 ", "yellow's one camera, no other sensor: {rigs}");
    let frames = std::fs::read_to_string(out.join("frames.txt")).unwrap_or_default();
    let frame_lines: Vec<&str> = frames.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(frame_lines.len(), 30 + 4, "a frame per pose");
    assert!(
        frame_lines[0]
            .ends_with(" 8 CAMERA 1 1 CAMERA 2 2 CAMERA 3 3 CAMERA 4 4 CAMERA 5 5 CAMERA 6 6 CAMERA 7 7 CAMERA 8 8"),
        "{}",
        frame_lines[0]
    );
    // Negative control: a camera that moves against camera 0 at one pose is not a rig.
    let mut moved = ds.clone();
    let brown = moved.trajectories.iter_mut().find(|t| t.name == "brown").unwrap_or_else(|| panic!("brown"));
    brown.views[8 * 3 + 2].world_from_camera.translation.x += 0.01;
    let e =
        ref_publish::export::export_colmap(&moved, &[], true, &dir.path().join("moved")).err().map(|e| e.to_string());
    assert!(e.as_deref().unwrap_or("").contains("camera cam2_yaw30 moves against camera 0 at pose 3"), "{e:?}");
    let plain = dir.path().join("plain");
    let files = ref_publish::export::export_colmap(&moved, &[], false, &plain).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(files.len(), 3, "no rig: cameras, images, points");
    let cameras = std::fs::read_to_string(out.join("cameras.txt")).unwrap_or_default();
    assert_eq!(cameras.lines().filter(|l| !l.starts_with('#')).count(), 9, "8 brown + 1 yellow camera");
    assert!(cameras.contains("1 PINHOLE 64 48 40.000"), "{cameras}");
    let images = std::fs::read_to_string(out.join("images.txt")).unwrap_or_default();
    let data: Vec<&str> = images.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(data.len(), 2 * 244, "two lines per image");
    // Check one pose: the camera centre -R^T t equals the drone position (60 m up or more).
    let f: Vec<f64> = data[0].split_whitespace().skip(1).take(7).map(|v| v.parse().unwrap_or(f64::NAN)).collect();
    let q = glam::DQuat::from_xyzw(f[1], f[2], f[3], f[0]);
    let centre = -(q.inverse() * glam::DVec3::new(f[4], f[5], f[6]));
    let v = &ds.trajectory("brown").unwrap_or_else(|| panic!("brown")).views[0];
    assert!((centre - v.drone_position).length() < 1e-6, "{centre:?} vs {:?}", v.drone_position);
    assert!(data[0].ends_with("brown/cam0_yaw0/00000.png"), "{}", data[0]);
    // The reference client reads it and finds the same camera centres.
    if let Some(python) = python_with(&["pycolmap", "numpy"]) {
        let report = run_helper(&python, "check_colmap.py", &[&out, &dir.path().join("ds")]);
        assert!(report.contains("\"images\": 244"), "{report}");
        // The rig: brown's 8 cameras on one drone, yellow's one; a frame per pose.
        assert!(report.contains("\"rigs\": {\"1\": 8, \"2\": 1}"), "{report}");
        assert!(report.contains("\"frames\": 34"), "{report}");
    }

    let pairs = dir.path().join("pairs");
    let files = ref_publish::export::export_pairs(&ds, false, &pairs).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(files.len(), 8 + 2, "one list per angle, the pooled list, the queries");
    let all = std::fs::read_to_string(pairs.join("pairs-yellow-cam3_yaw45.txt")).unwrap_or_default();
    assert_eq!(all.lines().count(), 4 * 30);
    let pooled = std::fs::read_to_string(pairs.join("pairs-yellow.txt")).unwrap_or_default();
    assert_eq!(pooled.lines().count(), 8 * 4 * 30, "every camera pooled");
    let queries = std::fs::read_to_string(pairs.join("queries_with_intrinsics-yellow.txt")).unwrap_or_default();
    assert_eq!(queries.lines().count(), 4);
    assert!(
        queries.lines().all(|l| l.starts_with("yellow/cam0_yaw0/") && l.contains(" PINHOLE 64 48 40.000")),
        "{queries}"
    );
    ref_publish::export::export_pairs(&ds, true, &pairs).unwrap_or_else(|e| panic!("{e}"));
    let pos = std::fs::read_to_string(pairs.join("pairs-yellow-cam0_yaw0.txt")).unwrap_or_default();
    assert!(pos.lines().count() <= 4 * 5 && pos.lines().count() >= 4 * 3, "{pos}");
    assert!(pos.lines().all(|l| l.starts_with("yellow/cam0_yaw0/") && l.contains(" brown/cam0_yaw0/")), "{pos}");
}

#[test]
fn mcap_is_deterministic_verifies_and_reads_in_the_reference_client() {
    let dir = tmp();
    let root = dir.path().join("ds");
    let ds = dataset(&root);
    let card = dataset_card(&ds, &SourceInfo::default(), &[]);
    let options = ref_publish::mcap::McapOptions::default();
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    let r = ref_publish::mcap::write_mcap(&ds, &card, &a, &options).unwrap_or_else(|e| panic!("{e}"));
    ref_publish::mcap::write_mcap(&ds, &card, &b, &options).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(std::fs::read(&a).unwrap_or_default(), std::fs::read(&b).unwrap_or_default(), "byte-identical");
    let s = ref_publish::mcap::verify_mcap(&a).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.images_checked, 8 * 30 + 4);
    assert_eq!((s.messages, s.channels), (r.messages, r.channels));
    if let Some(python) = python_with(&["mcap"]) {
        let report = run_helper(&python, "check_mcap.py", &[&a, &root]);
        assert!(report.contains("\"ok\": true"), "{report}");
    }
    // A flipped byte in the middle is found and named.
    let mut bytes = std::fs::read(&a).unwrap_or_default();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x5a;
    std::fs::write(&b, &bytes).unwrap_or_else(|e| panic!("{e}"));
    let e = err(ref_publish::mcap::verify_mcap(&b));
    assert!(e.contains("b.mcap"), "{e}");
}

#[test]
fn archive_takes_an_outside_results_folder_without_its_cache() {
    let dir = tmp();
    let ds = dataset(&dir.path().join("tiny"));
    let results = dir.path().join("results-tiny");
    for (rel, text) in
        [("sift/recall.md", "| table |"), ("recall_vs_angle.png", "png"), ("cache/sift/x.safetensors", "big")]
    {
        let p = results.join(rel);
        std::fs::create_dir_all(p.parent().unwrap_or(&results)).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
    }
    let card = dataset_card(&ds, &SourceInfo::default(), &[]);
    let a = dir.path().join("a.tar.zst");
    let r = write_archive(&ds, &card, Some(&results), &a, 3).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.files, ds.manifest.files.len() + 5, "card, sums, manifest, every file and two results");
    let dec =
        zstd::stream::decode_all(std::fs::read(&a).unwrap_or_default().as_slice()).unwrap_or_else(|e| panic!("{e}"));
    let mut archive = tar::Archive::new(dec.as_slice());
    let names: Vec<String> = archive
        .entries()
        .unwrap_or_else(|e| panic!("{e}"))
        .map(|e| e.unwrap_or_else(|e| panic!("{e}")).path().unwrap_or_else(|e| panic!("{e}")).display().to_string())
        .collect();
    assert!(names.contains(&"tiny/results/sift/recall.md".to_owned()), "{names:?}");
    assert!(names.contains(&"tiny/results/recall_vs_angle.png".to_owned()));
    assert!(!names.iter().any(|n| n.contains("cache")), "the feature cache is not published: {names:?}");
    verify_archive(&a).unwrap_or_else(|e| panic!("{e}"));
    // A results folder that does not exist is an error naming it.
    let e = err(write_archive(&ds, &card, Some(&dir.path().join("nope")), &a, 3));
    assert!(e.contains("nope"), "{e}");
}

/// Found by fuzz/mcap: a record whose string declares more bytes than it holds. mcap 0.26
/// reserves the declared length (up to 4 GiB of address space, never touched: peak RSS 14 MB)
/// before failing, which libFuzzer's malloc limit flags; the verifier must refuse it cleanly.
#[test]
fn an_mcap_with_an_oversized_string_is_damaged_not_a_crash() {
    let dir = tmp();
    let path = dir.path().join("found.mcap");
    let bytes: [u8; 172] = [
        63, 229, 2, 2, 117, 114, 97, 108, 32, 203, 0, 0, 49, 2, 93, 2, 112, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 64, 0, 0,
        0, 0, 0, 0, 0, 0, 0, 0, 255, 255, 255, 255, 255, 255, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        0, 0, 0, 0, 108, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 2,
        2, 2, 2, 2, 2, 2, 2, 37, 0, 0, 0, 0, 0, 0, 0, 2, 2, 2, 230, 2, 2, 2, 255, 255, 171, 255, 255, 137, 77, 67, 65,
        80, 48, 13, 10,
    ];
    std::fs::write(&path, bytes).unwrap_or_else(|e| panic!("{e}"));
    let e = err(ref_publish::mcap::verify_mcap(&path));
    assert!(e.contains("found.mcap") && e.contains("unreadable"), "{e}");
}

/// Found by fuzz/mcap: an attachment record shorter than its own header, on which mcap 0.26
/// panics (slicing past the record's end). The verifier reports it as damage, without
/// printing a panic.
#[test]
fn an_mcap_the_reader_panics_on_is_damaged_not_a_crash() {
    let dir = tmp();
    let path = dir.path().join("found.mcap");
    let bytes: [u8; 232] = [
        63, 229, 2, 2, 117, 114, 97, 108, 32, 203, 0, 0, 48, 2, 93, 2, 0, 0, 0, 124, 255, 255, 255, 0, 0, 235, 0, 0, 0,
        0, 0, 0, 0, 0, 0, 0, 0, 9, 35, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        0, 0, 0, 0, 0, 0, 0, 0, 0, 117, 0, 0, 0, 0, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120,
        120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120,
        120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120, 120,
        48, 120, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 128, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 2, 2, 2, 2, 2, 2, 2, 2, 37, 0, 0,
        0, 0, 0, 0, 0, 2, 0, 16, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 38, 2, 2, 2, 2, 2, 2, 2, 2, 2, 37, 0, 0, 0,
        0, 0, 0, 0, 2, 2, 2, 230, 2, 2, 2, 255, 255, 171, 255, 255, 137, 77, 67, 65, 80, 48, 13, 10,
    ];
    std::fs::write(&path, bytes).unwrap_or_else(|e| panic!("{e}"));
    let e = err(ref_publish::mcap::verify_mcap(&path));
    assert!(e.contains("found.mcap") && e.contains("malformed"), "{e}");
}
