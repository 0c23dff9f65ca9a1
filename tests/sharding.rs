//! Sharded stages through the binary: `extract --cache --shard`, `eval --shard` and
//! `eval --merge` give the bytes of a whole run, shards run at once without clashing, and a
//! merge names what is missing, stale, duplicated or scored with other settings instead of
//! writing a partial table.

use ref_testkit::cli::code::{INPUT, USAGE};
use std::path::Path;
use std::process::Stdio;

const BIN: &str = env!("CARGO_BIN_EXE_ref-dataset");

fn ok(args: &[&str]) -> String {
    ref_testkit::cli::ok(BIN, args)
}

/// The error of a run that must fail with exit code `code`.
fn fails(code: i32, args: &[&str]) -> String {
    ref_testkit::cli::fails(BIN, code, args)
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// SIFT with few keypoints: fast, and the recall table is not trivial on the tiny dataset.
const SIFT: [&str; 4] = ["--method", "sift", "--top-k", "96"];

fn eval_args<'a>(ds: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["eval", "--dataset", ds, "--out", out];
    a.extend_from_slice(&SIFT);
    a.extend_from_slice(extra);
    a
}

fn same_results(whole: &Path, merged: &Path, method: &str) {
    for f in ["recall.json", "recall.csv", "recall.md"] {
        let (a, b) = (whole.join(method).join(f), merged.join(method).join(f));
        assert!(read(&a) == read(&b), "{} differs from {}", b.display(), a.display());
    }
}

#[test]
fn sharded_extraction_and_evaluation_merge_to_the_bytes_of_a_whole_run() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("ds");
    ref_testkit::fixture::tiny_dataset(&ds);
    let (d, whole, sharded) = (s(&ds), s(&tmp.path().join("whole")), s(&tmp.path().join("sharded")));
    ok(&eval_args(&d, &whole, &[]));

    // Extraction into the evaluation cache, in 3 shards (one as a Slurm array task would).
    let cache = s(&tmp.path().join("sharded/cache"));
    let mut listed = 0;
    for i in 0..3 {
        let shard = format!("{i}/3");
        let mut cmd = ref_testkit::cli::command(BIN, &[]);
        cmd.args(["extract", "--dataset", &d, "--cache", &cache, "--json"]).args(SIFT);
        if i == 2 {
            cmd.args(["--shard", "auto"]).env("SLURM_ARRAY_TASK_ID", "2").env("SLURM_ARRAY_TASK_COUNT", "3");
        } else {
            cmd.args(["--shard", &shard]);
        }
        let o = cmd.output().unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "extract shard {shard}: {}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}"));
        listed += v["images"].as_u64().unwrap_or(0);
        assert_eq!(v["shard"]["index"].as_u64(), Some(i), "{v}");
    }
    assert_eq!(listed, 8 * 30 + 4, "the shards cover every image once");

    // Three evaluation shards at once: separate locks, separate part files.
    let children: Vec<_> = (0..3)
        .map(|i| {
            ref_testkit::cli::command(BIN, &[])
                .args(eval_args(&d, &sharded, &["--shard", &format!("{i}/3"), "--json"]))
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap_or_else(|e| panic!("cannot start eval shard {i}: {e}"))
        })
        .collect();
    for (i, c) in children.into_iter().enumerate() {
        let o = c.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "eval shard {i}: {}", String::from_utf8_lossy(&o.stderr));
    }
    for i in 0..3 {
        let part: serde_json::Value =
            serde_json::from_slice(&read(&tmp.path().join(format!("sharded/sift/shards/part.{i}of3.json"))))
                .unwrap_or_else(|e| panic!("{e}"));
        // The cache the extract shards filled is what eval reads: nothing extracted again.
        assert_eq!(part["run"]["cache"][0]["extracted"].as_u64(), Some(0), "shard {i}: {}", part["run"]);
    }
    assert!(!tmp.path().join("sharded/sift/recall.json").exists(), "shards write no table");
    ok(&eval_args(&d, &sharded, &["--merge"]));
    same_results(Path::new(&whole), Path::new(&sharded), "sift");
    assert!(
        read(&tmp.path().join("whole/recall_vs_angle.png")) == read(&tmp.path().join("sharded/recall_vs_angle.png"))
    );
    let run: serde_json::Value =
        serde_json::from_slice(&read(&tmp.path().join("sharded/sift/run.json"))).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(run["shards"].as_u64(), Some(3));

    // The pooled protocol (one candidate set) merges too; more shards than queries leave some
    // shards empty, which is no error.
    let (pw, ps) = (s(&tmp.path().join("pooled-whole")), s(&tmp.path().join("pooled-sharded")));
    ok(&eval_args(&d, &pw, &["--protocol", "pooled"]));
    for i in 0..5 {
        ok(&eval_args(&d, &ps, &["--protocol", "pooled", "--shard", &format!("{i}/5")]));
    }
    ok(&eval_args(&d, &ps, &["--protocol", "pooled", "--merge"]));
    same_results(Path::new(&pw), Path::new(&ps), "sift");
}

#[test]
fn a_merge_names_missing_stale_duplicated_and_mismatched_shards() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("ds");
    ref_testkit::fixture::tiny_dataset(&ds);
    let (d, out) = (s(&ds), s(&tmp.path().join("r")));
    let angles = ["--angles", "0,90"];
    let with = |extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = eval_args(&d, &out, &angles).into_iter().map(str::to_owned).collect();
        a.extend(extra.iter().map(|x| (*x).to_owned()));
        a
    };
    let okv = |v: Vec<String>| ok(&v.iter().map(String::as_str).collect::<Vec<_>>());
    let failv = |code: i32, v: Vec<String>| fails(code, &v.iter().map(String::as_str).collect::<Vec<_>>());
    let parts = tmp.path().join("r/sift/shards");

    let e = failv(INPUT, with(&["--merge"]));
    assert!(e.contains("no shard results"), "{e}");
    okv(with(&["--shard", "0/3"]));
    okv(with(&["--shard", "2/3"]));
    let e = failv(INPUT, with(&["--merge"]));
    assert!(e.contains("missing shard 1/3: run `eval --shard 1/3`"), "{e}");
    assert!(!tmp.path().join("r/sift/recall.json").exists(), "no partial table");

    // Shard 1 scored with other settings (fewer keypoints: another extractor fingerprint).
    let mut other: Vec<String> = vec!["eval".into(), "--dataset".into(), d.clone(), "--out".into(), out.clone()];
    other.extend(["--method", "sift", "--top-k", "64", "--angles", "0,90", "--shard", "1/3"].map(str::to_owned));
    okv(other);
    let e = failv(INPUT, with(&["--merge"]));
    assert!(e.contains("part.1of3.json") && e.contains("scored with another method configuration"), "{e}");
    okv(with(&["--shard", "1/3"]));

    // A stale part of a 2-shard run beside the 3-shard run.
    let stale = parts.join("part.0of2.json");
    std::fs::copy(parts.join("part.0of3.json"), &stale).unwrap_or_else(|e| panic!("{e}"));
    let e = failv(INPUT, with(&["--merge"]));
    assert!(e.contains("different shard counts") && e.contains("2 shards (0/2)"), "{e}");
    std::fs::remove_file(&stale).unwrap_or_else(|e| panic!("{e}"));

    // A part edited to claim another shard's query.
    let p1 = parts.join("part.1of3.json");
    let original = read(&p1);
    let mut v: serde_json::Value = serde_json::from_slice(&original).unwrap_or_else(|e| panic!("{e}"));
    let theirs: serde_json::Value =
        serde_json::from_slice(&read(&parts.join("part.0of3.json"))).unwrap_or_else(|e| panic!("{e}"));
    v["retrievals"][0] = theirs["retrievals"][0].clone();
    std::fs::write(&p1, serde_json::to_vec(&v).unwrap_or_default()).unwrap_or_else(|e| panic!("{e}"));
    let e = failv(INPUT, with(&["--merge"]));
    assert!(e.contains("outside its shard"), "{e}");
    // A part renamed as another shard.
    std::fs::write(&p1, &original).unwrap_or_else(|e| panic!("{e}"));
    std::fs::rename(&p1, parts.join("part.1of4.json")).unwrap_or_else(|e| panic!("{e}"));
    std::fs::copy(parts.join("part.0of3.json"), &p1).unwrap_or_else(|e| panic!("{e}"));
    std::fs::remove_file(parts.join("part.1of4.json")).unwrap_or_else(|e| panic!("{e}"));
    let e = failv(INPUT, with(&["--merge"]));
    assert!(e.contains("holds shard 0/3 but is named as shard 1/3"), "{e}");
    std::fs::write(&p1, &original).unwrap_or_else(|e| panic!("{e}"));
    okv(with(&["--merge"]));
    assert!(tmp.path().join("r/sift/recall.json").is_file());

    // Bad shard values.
    for bad in ["3/3", "x", "auto"] {
        let e = failv(USAGE, with(&["--shard", bad]));
        assert!(e.contains("--shard"), "{bad}: {e}");
        let e = fails(USAGE, &["extract", "--dataset", &d, "--cache", &out, "--method", "sift", "--shard", bad]);
        assert!(e.contains("--shard"), "{bad}: {e}");
    }
    let e = failv(USAGE, with(&["--shard", "0/2", "--merge"]));
    assert!(e.contains("cannot be used with"), "{e}");
}
