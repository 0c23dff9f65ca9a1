//! docs/ARCHITECTURE.md stays true: its crate table lists exactly each crate's dependencies
//! among our crates (from `cargo metadata`), every dependency points to a lower layer of its
//! layer table, and its third-party table lists every third-party dependency with exactly the
//! crates that use it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// `(package, normal dependency names)` of every workspace member.
fn metadata() -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(root())
        .output()
        .unwrap_or_else(|e| panic!("cargo metadata: {e}"));
    assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
    let mut deps = BTreeMap::new();
    for p in m["packages"].as_array().unwrap_or_else(|| panic!("no packages")) {
        let names: BTreeSet<String> = p["dependencies"]
            .as_array()
            .into_iter()
            .flatten()
            .filter(|d| d["kind"].is_null())
            .filter_map(|d| d["name"].as_str().map(str::to_owned))
            .collect();
        deps.insert(p["name"].as_str().unwrap_or_default().to_owned(), names);
    }
    deps
}

/// The rows of the Markdown table under `heading`, as cells.
fn table(doc: &str, heading: &str) -> Vec<Vec<String>> {
    let start = doc.find(heading).unwrap_or_else(|| panic!("no section {heading}"));
    let rest = &doc[start..];
    let end = rest[heading.len()..].find("\n## ").map_or(rest.len(), |e| e + heading.len());
    rest[..end]
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| crate") && !l.starts_with("| layer"))
        .map(|l| l.trim_matches('|').split(" | ").map(|c| c.trim().to_owned()).collect())
        .collect()
}

/// The names in backticks of a cell, or the comma-separated plain names.
fn names(cell: &str, backticked: bool) -> BTreeSet<String> {
    if backticked {
        cell.split('`').skip(1).step_by(2).map(str::to_owned).collect()
    } else {
        cell.split(',').map(|s| s.trim().to_owned()).filter(|s| !s.is_empty() && s != "—").collect()
    }
}

#[test]
fn the_architecture_document_matches_cargo_metadata() {
    let doc = std::fs::read_to_string(root().join("docs/ARCHITECTURE.md")).unwrap_or_else(|e| panic!("{e}"));
    let deps = metadata();
    let ours: BTreeSet<String> = deps.keys().cloned().collect();
    let mut problems = Vec::new();

    // The crate table: every member once, its dependencies among ours exactly.
    let crates = table(&doc, "## Crates");
    let mut listed = BTreeSet::new();
    for row in crates.iter().filter(|r| r[0].starts_with('`')) {
        if row.len() != 3 {
            problems.push(format!("malformed crate table row: {row:?}"));
            continue;
        }
        let name = row[0].split('`').nth(1).unwrap_or_default().to_owned();
        listed.insert(name.clone());
        let Some(actual) = deps.get(&name) else {
            problems.push(format!("{name} is in the table but not a workspace member"));
            continue;
        };
        let actual: BTreeSet<String> = actual.intersection(&ours).cloned().collect();
        let documented = names(&row[2], true);
        if documented != actual {
            problems.push(format!("{name}: the table says {documented:?}, Cargo.toml has {actual:?}"));
        }
    }
    for missing in ours.difference(&listed) {
        problems.push(format!("{missing} has no row in the crate table"));
    }

    // The layers: each dependency in a lower layer.
    let mut layer = BTreeMap::new();
    for row in table(&doc, "Dependency direction, in layers") {
        if let Ok(n) = row[0].parse::<u32>() {
            for c in names(&row[1], true) {
                layer.insert(c, n);
            }
        }
    }
    for (name, ds) in &deps {
        let Some(&l) = layer.get(name) else {
            problems.push(format!("{name} is in no layer"));
            continue;
        };
        for d in ds.intersection(&ours) {
            if layer.get(d).is_none_or(|&dl| dl >= l) {
                problems.push(format!("{name} (layer {l}) depends on {d} (layer {:?})", layer.get(d)));
            }
        }
    }

    // Third-party crates: each used one has a row naming exactly its users (the dev-only
    // testkit aside).
    let mut users: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (name, ds) in deps.iter().filter(|(n, _)| n.as_str() != "ref-testkit") {
        for d in ds.difference(&ours) {
            users.entry(d.clone()).or_default().insert(name.clone());
        }
    }
    let mut documented: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for row in table(&doc, "## Third-party crates") {
        if row[0].contains("(dev)") {
            continue;
        }
        // Crate names are the backticked words before the first parenthesis (features and
        // versions follow them).
        let head = row[0].split('(').next().unwrap_or_default();
        for n in names(head, true).into_iter().filter(|n| !n.starts_with('=')) {
            documented.insert(n, names(&row[1], false));
        }
    }
    for (dep, who) in &users {
        match documented.get(dep) {
            None => problems.push(format!("third-party crate {dep} (used by {who:?}) has no row")),
            Some(d) if d != who => {
                problems.push(format!("{dep}: the table says used by {d:?}, Cargo.toml has {who:?}"))
            }
            Some(_) => {}
        }
    }
    assert!(problems.is_empty(), "docs/ARCHITECTURE.md disagrees with the workspace:\n{}", problems.join("\n"));
}

/// The packages a plain `cargo build` / `cargo run` at the workspace root compiles (its default
/// members; normal and build dependencies).
fn default_build_packages(features: &[&str]) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut args = vec!["tree", "-e", "normal,build", "--prefix", "none", "--offline"];
    args.extend_from_slice(features);
    let out = std::process::Command::new(cargo)
        .args(&args)
        .current_dir(root())
        .output()
        .unwrap_or_else(|e| panic!("cargo tree: {e}"));
    assert!(out.status.success(), "cargo tree: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect()
}

#[test]
fn the_default_build_compiles_no_training_stack() {
    // The README's main job (`cargo run --release -- render ...` at the root) builds the default
    // members without features: burn (training only) must not be in it. The negative control:
    // with `--features train` it is.
    let default = default_build_packages(&[]);
    let trained = default_build_packages(&["--features", "train"]);
    assert!(default.contains("ref-nets") && default.contains("gemm"), "the tree was read: {default:?}");
    let burn: Vec<&String> = default.iter().filter(|p| p.starts_with("burn") || *p == "ref-train").collect();
    assert!(burn.is_empty(), "the default build compiles {burn:?}; training belongs behind `--features train`");
    assert!(trained.contains("burn") && trained.contains("ref-train"), "with --features train: {trained:?}");
}
