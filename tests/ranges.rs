//! The numeric-range table of `docs/reliability.md`, run: every refused value of every row
//! goes through the binary and must exit 2 with one error naming the argument, quickly, with
//! no panic and nothing written. A row that stops being checked fails here.

use std::path::Path;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_ref-dataset");

struct Row {
    command: Vec<String>,
    argument: String,
    refused: Vec<String>,
}

/// The rows of the table under `## Numeric ranges`.
fn rows() -> Vec<Row> {
    let doc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/reliability.md");
    let text = std::fs::read_to_string(&doc).unwrap_or_else(|e| panic!("{}: {e}", doc.display()));
    let section =
        text.split("## Numeric ranges").nth(1).unwrap_or_else(|| panic!("no range table in {}", doc.display()));
    let table = section.split("\n\n").find(|p| p.trim_start().starts_with("| command")).unwrap_or_default();
    let tick = |c: &str| c.split('`').skip(1).step_by(2).map(str::to_owned).collect::<Vec<_>>();
    table
        .lines()
        .skip(2)
        .map(|l| {
            let cells: Vec<&str> = l.trim().trim_matches('|').split('|').map(str::trim).collect();
            assert_eq!(cells.len(), 4, "a row of four cells: {l}");
            Row {
                command: cells[0].split_whitespace().map(str::to_owned).collect(),
                argument: tick(cells[1]).concat(),
                refused: tick(cells[3]),
            }
        })
        .collect()
}

/// Arguments each command needs besides the one tested (dropped when it is the tested one).
fn base(command: &[String], tmp: &Path, ds: &Path, image: &Path) -> Vec<(String, Option<String>)> {
    let t = |p: &str| Some(tmp.join(p).to_string_lossy().into_owned());
    let v = |s: &str| Some(s.to_owned());
    let pairs: Vec<(&str, Option<String>)> = match command.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
        ["render"] => vec![("--traj", v("brown")), ("--out", t("r")), ("--limit", v("1")), ("--size", v("32x24"))],
        ["traj", "plan"] => vec![("--out-dir", t("p"))],
        ["eval"] => vec![
            ("--dataset", Some(ds.to_string_lossy().into_owned())),
            ("--out", t("e")),
            ("--method", v("sift")),
            ("--no-verify", None),
            ("--max-queries", v("1")),
        ],
        ["extract"] => {
            vec![("--method", v("sift")), ("--out", t("f")), ("", Some(image.to_string_lossy().into_owned()))]
        }
        ["train"] => vec![
            ("--arch", v("ref")),
            ("--out", t("t/w.safetensors")),
            ("--render-size", v("64x48")),
            ("--crop", v("48")),
            ("--steps", v("1")),
            ("--quiet", None),
        ],
        ["publish"] => vec![("--dataset", Some(ds.to_string_lossy().into_owned())), ("--out", t("x.tar.zst"))],
        ["scene", "synth", "--kind", "tile"] => {
            vec![("--out", t("s.glb")), ("--texture-px", v("16")), ("--triangles", v("2"))]
        }
        ["bench", "render"] => vec![("--size", v("32x24")), ("--repeats", v("1"))],
        ["export", "colmap"] => {
            vec![("--dataset", Some(ds.to_string_lossy().into_owned())), ("--out", t("c")), ("--database", None)]
        }
        other => panic!("the test has no arguments for `{}`: add them", other.join(" ")),
    };
    pairs.into_iter().map(|(k, v)| (k.to_owned(), v)).collect()
}

/// The names an error may use for an argument: `--query-offset-m`, `query_offset_m`,
/// `query offset`.
fn names(argument: &str) -> Vec<String> {
    let bare = argument.trim_start_matches('-');
    let words = bare.split('-').filter(|w| !["m", "px", "deg"].contains(w)).collect::<Vec<_>>().join(" ");
    vec![argument.to_owned(), bare.replace('-', "_"), words]
}

fn listing(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            if e.path().is_dir() {
                stack.push(e.path());
            }
            out.push(e.path().to_string_lossy().into_owned());
        }
    }
    out.sort();
    out
}

#[test]
fn every_refused_value_in_the_range_table_exits_2_naming_its_argument() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = tmp.path().join("ds");
    ref_testkit::fixture::tiny_dataset(&ds);
    let image = ds.join("brown/cam0_yaw0/00004.png");
    let scratch = tmp.path().join("scratch");
    std::fs::create_dir_all(&scratch).unwrap_or_else(|e| panic!("{e}"));
    let rows = rows();
    assert!(rows.len() >= 30, "the table lost rows: {}", rows.len());
    let mut failures = Vec::new();
    let mut checked = 0;
    for row in &rows {
        assert!(
            !row.refused.is_empty() && row.argument.starts_with("--"),
            "{} {}",
            row.command.join(" "),
            row.argument
        );
        for value in &row.refused {
            let mut cmd = ref_testkit::cli::command(BIN, &[]);
            cmd.args(&row.command);
            for (k, v) in base(&row.command, &scratch, &ds, &image) {
                if k == row.argument {
                    continue;
                }
                if !k.is_empty() {
                    cmd.arg(&k);
                }
                if let Some(v) = v {
                    cmd.arg(v);
                }
            }
            cmd.arg(format!("{}={value}", row.argument));
            let before = listing(&scratch);
            let start = Instant::now();
            let o = cmd.output().unwrap_or_else(|e| panic!("{e}"));
            let err = String::from_utf8_lossy(&o.stderr).into_owned();
            let what = format!("{} {}={value}", row.command.join(" "), row.argument);
            if o.status.code() != Some(2) {
                failures.push(format!("{what}: exit {:?}, stderr: {err}", o.status.code()));
            } else if !names(&row.argument).iter().any(|n| err.contains(n.as_str())) {
                failures.push(format!("{what}: the error does not name the argument: {err}"));
            } else if err.contains("panicked") {
                failures.push(format!("{what}: panicked: {err}"));
            } else if listing(&scratch) != before {
                let after = listing(&scratch);
                let new: Vec<_> = after.iter().filter(|p| !before.contains(p)).take(3).collect();
                failures.push(format!("{what}: wrote {} files, e.g. {new:?}", after.len() - before.len()));
            }
            if start.elapsed() > Duration::from_secs(60) {
                failures.push(format!("{what}: took {:?} to refuse", start.elapsed()));
            }
            checked += 1;
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {checked} refused values not refused cleanly:\n{}",
        failures.len(),
        failures.join("\n")
    );
    // The control: an accepted value of a row runs (the table's harness can tell the two apart).
    let o = ref_testkit::cli::command(BIN, &[])
        .args(["extract", "--method", "sift", "--top-k=1", "--out"])
        .arg(scratch.join("f"))
        .arg(&image)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(o.status.success(), "extract --top-k=1: {}", String::from_utf8_lossy(&o.stderr));
}
