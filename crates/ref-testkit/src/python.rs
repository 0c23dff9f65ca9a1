//! Python peers: an interpreter with the modules a check needs, and the helper scripts under
//! `tests/helpers/`.

use std::path::{Path, PathBuf};

/// A Python interpreter with the given modules (`REF_PYTHON`, else `python3`), for the checks
/// with real clients. `None` (and a "SKIPPED" line) when there is none, unless
/// `REF_REQUIRE_PEERS=1` (CI), which makes it a failure.
pub fn python_with(modules: &[&str]) -> Option<PathBuf> {
    let python = std::env::var_os("REF_PYTHON").map(PathBuf::from).unwrap_or_else(|| "python3".into());
    let imports = format!("import {}", modules.join(", "));
    let ok = std::process::Command::new(&python).args(["-c", &imports]).output().is_ok_and(|o| o.status.success());
    if ok {
        return Some(python);
    }
    let msg = format!(
        "no Python with {} ({}); set REF_PYTHON or run `pip install {}`",
        modules.join(", "),
        python.display(),
        modules.join(" ")
    );
    if std::env::var("REF_REQUIRE_PEERS").is_ok_and(|v| v == "1") {
        panic!("{msg} (REF_REQUIRE_PEERS=1)");
    }
    crate::skip(&msg);
    None
}

/// `tests/helpers/<script>` of the workspace.
pub fn helper(script: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/helpers").join(script)
}

/// Runs a helper script under `tests/helpers/` and returns its stdout; panics with its output
/// when it fails.
pub fn run_helper(python: &Path, script: &str, args: &[&Path]) -> String {
    let path = helper(script);
    let o = std::process::Command::new(python)
        .arg(&path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (out, err) = (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned());
    assert!(o.status.success(), "{script} failed:\n{out}\n{err}");
    out
}
