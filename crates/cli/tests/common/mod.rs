//! Helpers shared by the CLI's integration tests (`mod common;` in each test file): running the
//! binary, its outputs as text, the MIMU4444BT excerpt imported into a folder, and editing CSV
//! text line by line. Each test file uses some of them, hence the `dead_code` allowance.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `gyrofree` binary built for these tests, as a command to add arguments to.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gyrofree"))
}

/// Runs `gyrofree args` in the folder `dir` and waits for it.
pub fn gyrofree(args: &[&str], dir: &Path) -> Output {
    bin()
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the binary runs")
}

/// A run's stderr as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Checks that a run succeeded (showing its stderr otherwise) and returns its stdout as text.
#[track_caller]
pub fn ok(out: &Output) -> String {
    assert!(out.status.success(), "stderr: {}", stderr(out));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The MIMU4444BT recording excerpt of crate `arrays`' tests.
pub fn excerpt() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../arrays/tests/data/exp_1_excerpt.bin")
}

/// The excerpt imported into `dir/imp/` (`layout.csv`, `data.csv`, `reference.csv`).
#[track_caller]
pub fn imported(dir: &Path) {
    let fx = excerpt();
    ok(&gyrofree(
        &["import", "mimu4444bt", fx.to_str().unwrap(), "--out", "imp"],
        dir,
    ));
}

/// Writes `text` to `dir/name` and returns that path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `text` with every line passed through `f` (the header is line 0).
pub fn per_line(text: &str, f: impl Fn(usize, &str) -> String) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| f(i, l) + "\n")
        .collect()
}

/// `calibrate-array` on the imported excerpt (`imported`) with its reference, writing
/// `dir/cal.csv`; checks that it succeeded and returns its run.
#[track_caller]
pub fn calibrated(dir: &Path) -> Output {
    let out = gyrofree(
        &[
            "calibrate-array",
            "--layout",
            "imp/layout.csv",
            "--data",
            "imp/data.csv",
            "--reference",
            "imp/reference.csv",
            "-o",
            "cal.csv",
        ],
        dir,
    );
    ok(&out);
    out
}
