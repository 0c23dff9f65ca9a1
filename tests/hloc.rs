//! Any method through hloc's exchange files, end to end through the binary on the tiny
//! dataset: our SIFT written as hloc's `features.h5` (by `extract --out x.h5`, and by h5py in
//! the Python recipe `tests/helpers/hloc_method.py`) and read back by `eval --features` gives
//! the recall rows of `eval --method sift`, byte for byte (the features are the same float32
//! values, so MNN and RANSAC see the same correspondences); so do a folder of our feature files
//! and a `matches.h5` holding our own MNN matches (in hloc's old pair names, half of the pairs
//! stored reversed). Missing images and pairs are named before anything is scored, and
//! `--shard`/`--merge` work on stored methods.

use ref_testkit::cli::code::{DAMAGED, INPUT, USAGE};
use std::path::Path;
use std::process::{Output, Stdio};
use std::sync::{Mutex, MutexGuard};

use ref_hloc::{FeaturesFile, FeaturesWriter, MatchesWriter, PairNaming};

/// Held while this process has an HDF5 file open and while it starts a child: libhdf5 opens
/// files without close-on-exec, so a child started by another test's thread meanwhile would
/// inherit the descriptor, and with it the file's lock, until it exits.
static HDF5_OPEN: Mutex<()> = Mutex::new(());

fn hdf5_open() -> MutexGuard<'static, ()> {
    HDF5_OPEN.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

const BIN: &str = env!("CARGO_BIN_EXE_ref-dataset");

fn run(args: &[&str]) -> Output {
    let child = {
        let _no_hdf5_open = hdf5_open();
        ref_testkit::cli::command(BIN, args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run ref-dataset: {e}"))
    };
    child.wait_with_output().unwrap_or_else(|e| panic!("ref-dataset {args:?}: {e}"))
}

fn ok(args: &[&str]) -> String {
    ref_testkit::cli::expect_ok(args, &run(args))
}

fn fails(code: i32, args: &[&str]) -> String {
    ref_testkit::cli::expect_fail(code, args, &run(args))
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn json(p: &Path) -> serde_json::Value {
    let bytes = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The recall rows and retrievals of a results folder: what must not depend on where the
/// features came from.
fn rows(results: &Path) -> (serde_json::Value, serde_json::Value) {
    let v = json(&results.join("recall.json"));
    (v["rows"].clone(), v["retrievals"].clone())
}

/// SIFT with few keypoints: fast, and the recall table is not trivial on the tiny dataset.
const TOP_K: &str = "96";

/// The tiny dataset with `eval --method sift` run on it and our SIFT features extracted both
/// as an hloc file and as a folder of feature files.
struct Setup {
    tmp: tempfile::TempDir,
    ds: String,
}

impl Setup {
    fn new() -> Setup {
        let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let ds = tmp.path().join("ds");
        ref_testkit::fixture::tiny_dataset(&ds);
        let d = s(&ds);
        ok(&["eval", "--dataset", &d, "--out", &s(&tmp.path().join("ours")), "--method", "sift", "--top-k", TOP_K]);
        let h5 = s(&tmp.path().join("sift.h5"));
        ok(&["extract", "--dataset", &d, "--method", "sift", "--top-k", TOP_K, "--out", &h5]);
        ok(&["extract", "--dataset", &d, "--method", "sift", "--top-k", TOP_K, "--out", &s(&tmp.path().join("feats"))]);
        Setup { tmp, ds: d }
    }

    fn path(&self, rel: &str) -> std::path::PathBuf {
        self.tmp.path().join(rel)
    }

    fn ours(&self) -> (serde_json::Value, serde_json::Value) {
        rows(&self.path("ours/sift"))
    }

    fn eval(&self, out: &str, extra: &[&str]) -> String {
        let mut a = vec!["eval", "--dataset", &self.ds, "--out"];
        let out = s(&self.path(out));
        a.push(&out);
        a.extend_from_slice(extra);
        ok(&a)
    }

    /// Every (query, reference) image name of the dataset.
    fn pairs(&self) -> Vec<(String, String)> {
        let ds = ref_dataset_format::Dataset::open(Path::new(&self.ds)).unwrap_or_else(|e| panic!("{e}"));
        let images = |t: &str| -> Vec<String> {
            ds.trajectory(t).map(|t| t.views.iter().map(|v| v.image.clone()).collect()).unwrap_or_default()
        };
        let (q, r) = (images("yellow"), images("brown"));
        assert!(!q.is_empty() && !r.is_empty());
        q.iter().flat_map(|q| r.iter().map(move |r| (q.clone(), r.clone()))).collect()
    }
}

/// Our MNN matches of every pair written as hloc's `matches.h5` (old `_` names; every other
/// pair stored the other way round, as `matches0` of the reference), leaving out `skip`.
fn write_matches(setup: &Setup, path: &Path, skip: Option<usize>) {
    let _open = hdf5_open();
    let f = FeaturesFile::open(&setup.path("sift.h5")).unwrap_or_else(|e| panic!("{e}"));
    let mut w = MatchesWriter::create(path, PairNaming::Old).unwrap_or_else(|e| panic!("{e}"));
    for (k, (q, r)) in setup.pairs().iter().enumerate() {
        if Some(k) == skip {
            continue;
        }
        let (fq, fr) = (f.read(q).unwrap_or_else(|e| panic!("{e}")), f.read(r).unwrap_or_else(|e| panic!("{e}")));
        let m =
            ref_match::match_features(&fq, &fr, &ref_match::MatchConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let written = if k % 2 == 0 {
            let mut m0 = vec![-1i32; fq.len()];
            let mut s0 = vec![0f32; fq.len()];
            for x in &m {
                m0[x.query as usize] = x.reference as i32;
                s0[x.query as usize] = x.similarity;
            }
            w.write(q, r, &m0, &s0)
        } else {
            let mut m0 = vec![-1i32; fr.len()];
            let mut s0 = vec![0f32; fr.len()];
            for x in &m {
                m0[x.reference as usize] = x.query as i32;
                s0[x.reference as usize] = x.similarity;
            }
            w.write(r, q, &m0, &s0)
        };
        written.unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn stored_features_and_matches_score_as_our_own_sift() {
    let setup = Setup::new();
    let ours = setup.ours();
    assert!(ours.0.as_array().is_some_and(|r| r.len() == 9), "8 angles and the mean: {}", ours.0);

    // hloc features.h5 written by `extract --out sift.h5`.
    let h5 = s(&setup.path("sift.h5"));
    let out = setup.eval("h5", &["--features", &h5]);
    assert!(out.contains("external(sift.h5)"), "{out}");
    let result = json(&setup.path("h5/external-sift/recall.json"));
    assert_eq!(result["method"], "external(sift.h5)");
    assert_eq!(result["extractors"][0]["method"], "external");
    assert!(result["extractors"][0]["fingerprint"].as_str().is_some_and(|f| f.starts_with("hloc-features:sha256:")));
    assert_eq!(result["method_config"]["features"]["file"], "sift.h5");
    assert_eq!(rows(&setup.path("h5/external-sift")), ours, "hloc features.h5 of our SIFT");

    // A folder of our feature files.
    setup.eval("folder", &["--features", &s(&setup.path("feats"))]);
    assert_eq!(rows(&setup.path("folder/external-feats")), ours, "a folder of our feature files");

    // Our own MNN matches as an hloc matches.h5, verified by RANSAC without matching again.
    let m = setup.path("mnn.h5");
    write_matches(&setup, &m, None);
    setup.eval("matches", &["--features", &h5, "--matches", &s(&m)]);
    let result = json(&setup.path("matches/external-mnn/recall.json"));
    assert_eq!(result["method"], "external(sift.h5+mnn.h5)");
    assert_eq!(result["extractors"][1]["method"], "external-matches");
    assert!(result["method_config"].get("matching").is_none(), "no MNN: {}", result["method_config"]);
    assert_eq!(rows(&setup.path("matches/external-mnn")), ours, "stored MNN matches");

    // Shards of a stored method merge into the bytes of a whole run.
    for i in 0..2 {
        setup.eval("sharded", &["--features", &h5, "--shard", &format!("{i}/2")]);
    }
    setup.eval("sharded", &["--features", &h5, "--merge"]);
    for f in ["recall.json", "recall.csv", "recall.md"] {
        let (a, b) = (setup.path("h5/external-sift").join(f), setup.path("sharded/external-sift").join(f));
        assert!(std::fs::read(&a).ok() == std::fs::read(&b).ok(), "{} differs from {}", b.display(), a.display());
    }
}

#[test]
fn missing_images_and_pairs_are_named_before_scoring() {
    let setup = Setup::new();
    let pairs = setup.pairs();
    // features.h5 without one reference image.
    let (gone_q, gone_r) = &pairs[7];
    let open = hdf5_open();
    let f = FeaturesFile::open(&setup.path("sift.h5")).unwrap_or_else(|e| panic!("{e}"));
    let partial = setup.path("partial.h5");
    let mut w = FeaturesWriter::create(&partial).unwrap_or_else(|e| panic!("{e}"));
    for name in f.names().unwrap_or_else(|e| panic!("{e}")) {
        if &name != gone_r {
            w.write(&name, &f.read(&name).unwrap_or_else(|e| panic!("{e}"))).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    drop(f);
    drop(open);
    let out = s(&setup.path("r"));
    let e = fails(INPUT, &["eval", "--dataset", &setup.ds, "--out", &out, "--features", &s(&partial)]);
    assert!(e.contains(&format!("`{gone_r}`")) && e.contains("no features for 1 of the"), "{e}");
    assert!(!setup.path("r/external-partial/recall.json").exists());

    // matches.h5 without one pair.
    let m = setup.path("holes.h5");
    write_matches(&setup, &m, Some(7));
    let h5 = s(&setup.path("sift.h5"));
    let e = fails(INPUT, &["eval", "--dataset", &setup.ds, "--out", &out, "--features", &h5, "--matches", &s(&m)]);
    assert!(e.contains(&format!("`{gone_q} {gone_r}`")) && e.contains("no matches for 1 of the"), "{e}");

    // Files that are not hloc's.
    let e = fails(
        USAGE,
        &["eval", "--dataset", &setup.ds, "--out", &out, "--features", &s(&setup.path("ds/manifest.json"))],
    );
    assert!(e.contains("--features") && e.contains("manifest.json"), "{e}");
    let junk = setup.path("junk.h5");
    std::fs::write(&junk, b"not hdf5").unwrap_or_else(|e| panic!("{e}"));
    let e = fails(INPUT, &["eval", "--dataset", &setup.ds, "--out", &out, "--features", &s(&junk)]);
    assert!(e.contains("junk.h5") && e.contains("not an HDF5 file"), "{e}");
}

/// The Python recipe: h5py writes our own SIFT features (read from `extract`'s files) in
/// hloc's layout, as hloc writes them (`libver="latest"`); `eval --features` on them gives
/// `eval --method sift`'s rows. With `--matches` OpenCV's brute-force mutual nearest
/// neighbours of the same descriptors are stored and verified; with `--method orb` an OpenCV
/// method that is not ours runs through the same path.
#[test]
fn the_python_recipe_writes_hloc_files_that_score_as_ours() {
    let Some(python) = ref_testkit::python::python_with(&["cv2", "numpy", "h5py"]) else { return };
    let setup = Setup::new();
    let ours = setup.ours();
    let bin = Path::new(env!("CARGO_BIN_EXE_ref-dataset"));
    let recipe = |work: &str, extra: &[&str]| -> serde_json::Value {
        let mut args: Vec<std::path::PathBuf> = vec![
            "--dataset".into(),
            setup.ds.clone().into(),
            "--bin".into(),
            bin.into(),
            "--work".into(),
            setup.path(work),
        ];
        args.extend(extra.iter().map(std::path::PathBuf::from));
        let refs: Vec<&Path> = args.iter().map(|p| p.as_path()).collect();
        let out = {
            let _no_hdf5_open = hdf5_open();
            ref_testkit::python::run_helper(&python, "hloc_method.py", &refs)
        };
        let last = out.lines().last().unwrap_or_default();
        assert!(out.contains("| mean"), "the table is printed: {out}");
        serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {out}"))
    };
    let feats = s(&setup.path("feats"));
    let v = recipe("py", &["--method", "ours", "--ours-features", &feats]);
    let results = Path::new(v["results"].as_str().unwrap_or_default()).to_path_buf();
    assert_eq!(rows(&results), ours, "h5py-written features.h5 of our SIFT");

    let v = recipe("py-matches", &["--method", "ours", "--ours-features", &feats, "--matches"]);
    let results = Path::new(v["results"].as_str().unwrap_or_default()).to_path_buf();
    let (m_rows, _) = rows(&results);
    // OpenCV's L2 brute force on the same unit descriptors finds the same mutual nearest
    // neighbours except for near-ties in float rounding; the recall rows agree here.
    assert_eq!(m_rows, ours.0, "OpenCV's mutual NN of our descriptors");

    let v = recipe("py-orb", &["--method", "orb", "--nfeatures", "200", "--as-half"]);
    let results = Path::new(v["results"].as_str().unwrap_or_default()).to_path_buf();
    assert!(results.join("recall.json").is_file(), "{v}");
}

#[test]
fn hloc_files_libhdf5_crashes_on_are_refused_as_damaged_not_a_crash() {
    // Three inputs of the `hloc` fuzz target on which libhdf5 1.10 dies (SIGSEGV: a null read
    // in its metadata cache while it lists a group; a memcpy of size -1): `eval` walks every h5
    // file in a child process first and refuses these with exit 4 and the file named.
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("ds");
    ref_testkit::fixture::tiny_dataset(&ds);
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../ref-hloc/tests/data");
    for k in [4, 5, 6] {
        let f = data.join(format!("fuzz-hloc-{k}.h5"));
        let out = s(&tmp.path().join(format!("out{k}")));
        let e = fails(DAMAGED, &["eval", "--dataset", &s(&ds), "--out", &out, "--features", &s(&f)]);
        assert!(e.contains(&format!("fuzz-hloc-{k}.h5")) && e.contains("libhdf5 crashed"), "{e}");
        let e =
            fails(DAMAGED, &["eval", "--dataset", &s(&ds), "--out", &out, "--features", &s(&f), "--matches", &s(&f)]);
        assert!(e.contains("libhdf5 crashed"), "{e}");
    }
    // A 27 KB file on which libhdf5 allocates 4.2 GB over 10 s while opening it: the walk's
    // memory bound stops it at once, and `eval` refuses it as damaged without opening it.
    let f = data.join("fuzz-hloc-7.h5");
    let e = fails(DAMAGED, &["eval", "--dataset", &s(&ds), "--out", &s(&tmp.path().join("o7")), "--features", &s(&f)]);
    assert!(e.contains("fuzz-hloc-7.h5") && e.contains("needs more than 1024 MiB of memory"), "{e}");
    // Negative control: a damaged file libhdf5 survives is refused with the walk's own error
    // (exit 3, the group named), not called a crash or a memory bomb.
    let f = data.join("fuzz-hloc-3.h5");
    let e = fails(INPUT, &["eval", "--dataset", &s(&ds), "--out", &s(&tmp.path().join("o3")), "--features", &s(&f)]);
    assert!(!e.contains("libhdf5 crashed") && !e.contains("memory") && e.contains("fuzz-hloc-3.h5"), "{e}");
    assert!(e.contains("group `"), "{e}");
}
