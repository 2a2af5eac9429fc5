//! `gyrofree layout info` end to end: solution classes, bounds against the library, bad input.

mod common;

use std::path::Path;
use std::process::Output;

use common::gyrofree;

use kinematics::{Layout, Vec3};

fn write_layout(dir: &Path, name: &str, layout: &Layout, noise: Option<&[f64]>) {
    let mut buf = Vec::new();
    formats::write_layout(&mut buf, layout, false, noise).unwrap();
    std::fs::write(dir.join(name), buf).unwrap();
}

fn stdout(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "stderr: {err}");
    String::from_utf8(out.stdout.clone()).unwrap()
}

/// The three numbers after `label` on the line that starts with it.
fn triple(text: &str, label: &str) -> Vec3 {
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with(label))
        .unwrap_or_else(|| panic!("no line '{label}' in:\n{text}"));
    let inner = line.split('[').nth(1).unwrap().split(']').next().unwrap();
    let v: Vec<f64> = inner
        .split(',')
        .map(|s| s.trim().parse().unwrap())
        .collect();
    Vec3::new(v[0], v[1], v[2])
}

#[test]
fn twelve_sensors_bounds_match_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let layout = simgen::random_layout(12, 0.3, 4);
    write_layout(dir.path(), "l.csv", &layout, None);
    let text = stdout(&gyrofree(
        &[
            "layout",
            "info",
            "l.csv",
            "--rate",
            "-1,2,3",
            "--noise-sigma",
            "0.02",
        ],
        dir.path(),
    ));
    assert!(text.contains("12 sensors"), "{text}");
    assert!(text.contains("H = [s c] (12x6): rank 6"), "{text}");
    assert!(text.contains("(12x12, linear solver): rank 12"), "{text}");
    assert!(text.contains("linear solver also applies"), "{text}");
    let rate = Vec3::new(-1.0, 2.0, 3.0);
    let b = recon::crb::crb(&layout, &rate, &[0.02; 12]).unwrap();
    // Printed with five significant digits.
    for (label, want) in [
        ("σ_L", b.accel),
        ("Ω̇", b.ang_accel),
        ("Ω (rad/s)", b.ang_rate),
    ] {
        let got = triple(&text, label);
        for k in 0..3 {
            assert!(
                (got[k] / want[k] - 1.0).abs() < 1e-4,
                "{label}: {got} vs {want}"
            );
        }
    }
    assert!(text.contains("worst direction of Ω"), "{text}");
    assert!(!text.contains("unbounded"), "{text}");
}

#[test]
fn nine_sensors_have_a_singular_cone_and_noise_column_is_used() {
    let dir = tempfile::tempdir().unwrap();
    let layout = simgen::random_layout(9, 0.3, 4);
    write_layout(dir.path(), "l.csv", &layout, Some(&[0.05; 9]));
    let text = stdout(&gyrofree(&["layout", "info", "l.csv"], dir.path()));
    assert!(text.contains("up to four ± branch pairs"), "{text}");
    assert!(text.contains("needs N >= 12"), "{text}");
    assert!(text.contains("noise column"), "{text}");
    let b = recon::crb::crb(&layout, &Vec3::new(1.0, 1.0, 1.0), &[0.05; 9]).unwrap();
    let got = triple(&text, "Ω (rad/s)");
    assert!(
        (got.x / b.ang_rate.x - 1.0).abs() < 1e-4,
        "{got} vs {}",
        b.ang_rate
    );
    let worst = text
        .lines()
        .find(|l| l.starts_with("worst direction"))
        .unwrap();
    assert!(worst.contains("unbounded"), "{text}");
}

#[test]
fn eleven_sensors_unique_up_to_sign_and_rate_zero_is_unbounded() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(
        dir.path(),
        "l.csv",
        &simgen::random_layout(11, 0.3, 9),
        None,
    );
    let text = stdout(&gyrofree(
        &["layout", "info", "l.csv", "--rate=0,0,0"],
        dir.path(),
    ));
    assert!(text.contains("unique up to sign"), "{text}");
    assert!(text.contains("default; set --noise-sigma"), "{text}");
    assert!(text.contains("unbounded"), "{text}");
    assert!(text.contains("it scales as 1/|Ω|"), "{text}");
}

#[test]
fn degenerate_and_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    // Every sensor at the origin: no lever arms, H has rank 3.
    std::fs::write(
        dir.path().join("flat.csv"),
        "name,x,y,z,dx,dy,dz\na,0,0,0,1,0,0\nb,0,0,0,0,1,0\nc,0,0,0,0,0,1\nd,0,0,0,1,1,0\n\
         e,0,0,0,0,1,1\nf,0,0,0,1,0,1\ng,0,0,0,1,1,1\nh,0,0,0,1,2,3\ni,0,0,0,3,2,1\n",
    )
    .unwrap();
    let text = stdout(&gyrofree(&["layout", "info", "flat.csv"], dir.path()));
    assert!(text.contains("rank 3"), "{text}");
    assert!(text.contains("not available"), "{text}");

    for (args, needle) in [
        (vec!["layout", "info", "missing.csv"], "missing.csv"),
        (
            vec!["layout", "info", "flat.csv", "--noise-sigma", "-1"],
            "-1",
        ),
        (vec!["layout", "info", "flat.csv", "--rate", "1,2"], "X,Y,Z"),
    ] {
        let out = gyrofree(&args, dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one sentence: {err}");
        assert!(err.contains(needle), "'{needle}' not in: {err}");
    }
    let help = gyrofree(&["layout", "info", "--help"], dir.path());
    assert!(String::from_utf8_lossy(&help.stdout).contains("Example:"));
}
