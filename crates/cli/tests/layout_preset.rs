//! `gyrofree layout preset` end to end: every preset round-trips exactly through the layout CSV
//! and is recognised by its closed-form solver; bad flags are refused with exit code 2.

mod common;

use std::path::Path;
use std::process::Output;

use kinematics::Layout;

fn gyrofree(args: &[&str]) -> Output {
    common::bin().args(args).output().expect("the binary runs")
}

fn read_back(out: &Output, dir: &Path) -> Layout {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = dir.join("l.csv");
    std::fs::write(&path, &out.stdout).unwrap();
    formats::read_layout(&path).unwrap().layout
}

fn assert_bad_input(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(needle), "'{needle}' not in: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.stdout.is_empty(), "nothing on stdout after an error");
}

#[test]
fn ballistometer_round_trips_and_is_recognised() {
    let dir = tempfile::tempdir().unwrap();
    let got = read_back(
        &gyrofree(&[
            "layout",
            "preset",
            "ballistometer",
            "--rb",
            "0.2",
            "--ab",
            "0.05",
        ]),
        dir.path(),
    );
    assert_eq!(got, layouts::ballistometer(0.2, 0.05).unwrap());
    let solver = layouts::build_solver("ballistometer", &got, &recon::Options::default());
    assert!(matches!(solver, Some(Ok(_))));
    let default = read_back(
        &gyrofree(&["layout", "preset", "ballistometer"]),
        dir.path(),
    );
    assert_eq!(
        default,
        layouts::ballistometer(layouts::DEFAULT_RB, layouts::DEFAULT_AB).unwrap()
    );
}

#[test]
fn three_two_and_variant_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let got = read_back(
        &gyrofree(&["layout", "preset", "3-2-2-2", "--arm", "0.05"]),
        dir.path(),
    );
    assert_eq!(got, layouts::three_two_two_two(0.05).unwrap());
    let solver = layouts::build_solver("3-2-2-2", &got, &recon::Options::default());
    assert!(matches!(solver, Some(Ok(_))));
    let var = read_back(
        &gyrofree(&["layout", "preset", "3-2-2-2-variant", "--ab", "0.02"]),
        dir.path(),
    );
    assert_eq!(
        var,
        layouts::three_two_two_two_variant(layouts::DEFAULT_RB, 0.02).unwrap()
    );
}

#[test]
fn bad_flags_are_refused() {
    assert_bad_input(
        &gyrofree(&[
            "layout",
            "preset",
            "ballistometer",
            "--rb",
            "0.1",
            "--ab",
            "0.1",
        ]),
        "degenerate",
    );
    assert_bad_input(
        &gyrofree(&["layout", "preset", "3-2-2-2", "--arm", "-1"]),
        "positive",
    );
    assert_bad_input(
        &gyrofree(&["layout", "preset", "ballistometer", "--arm", "0.1"]),
        "--arm",
    );
    assert_bad_input(
        &gyrofree(&["layout", "preset", "3-2-2-2", "--ab", "0.1"]),
        "--ab",
    );
    assert_bad_input(&gyrofree(&["layout", "preset", "hexapod"]), "hexapod");
}

#[test]
fn help_shows_an_example() {
    let out = gyrofree(&["layout", "preset", "--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(text.contains("Example:") && text.contains("gyrofree layout preset"));
}
