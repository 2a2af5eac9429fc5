//! `gyrofree simulate` end to end: the paper's example, reproducibility, and bad input.

mod common;

use std::process::Output;

use common::{gyrofree, write};

use kinematics::{Motion, Vec3, ideal_output};

const PAPER_LAYOUT: &str = "# the paper's example sensor\nname,x,y,z,dx,dy,dz\na1,0.3,0,0,0,1,0\n";

fn assert_bad_input(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one sentence: {err}");
    assert!(err.contains(needle), "'{needle}' not in: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn paper_example_matches_the_library_to_1e12() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "l.csv", PAPER_LAYOUT);
    let out = gyrofree(
        &[
            "simulate", "--layout", "l.csv", "--paper", "--motion", "m.csv", "--data", "d.csv",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let motion = formats::read_motion(dir.path().join("m.csv")).unwrap();
    let layout = formats::read_layout(dir.path().join("l.csv"))
        .unwrap()
        .layout;
    let data = formats::read_data(dir.path().join("d.csv"), &layout, Default::default()).unwrap();
    assert_eq!(motion.t.len(), 100);
    assert_eq!(data.t, motion.t);
    let record = simgen::generate_motion(
        &simgen::MotionProfile::paper(),
        &simgen::MotionOptions::paper(),
    )
    .unwrap();
    for i in 0..100 {
        assert_eq!(motion.t[i], i as f64);
        // The file round-trips f64 exactly, so the only difference allowed is none; 1e-12 is the
        // issue's requirement and the scale of the values is O(10).
        let (a, b): (Motion, Motion) = (motion.motion[i], record.motion[i]);
        for (x, y) in a.to_array().iter().zip(b.to_array().iter()) {
            assert!((x - y).abs() <= 1e-12);
        }
        let p = ideal_output(&b, &Vec3::new(0.3, 0.0, 0.0), &Vec3::y());
        assert!((data.rows[i][0] - p).abs() <= 1e-12);
    }
}

#[test]
fn same_seed_same_bytes_and_noise_changes_only_data() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "l.csv",
        "name,x,y,z,dx,dy,dz\na,0.1,0,0,0,1,0\nb,0,0.1,0,0,0,1\n",
    );
    let run = |seed: &str, tag: &str| {
        let m = format!("m{tag}.csv");
        let d = format!("d{tag}.csv");
        let out = gyrofree(
            &[
                "simulate",
                "--layout",
                "l.csv",
                "--paper",
                "--noise",
                "0.01",
                "--seed",
                seed,
                "--initial-rate",
                "-1,0.5,2",
                "--motion",
                &m,
                "--data",
                &d,
            ],
            dir.path(),
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
        (read(&m), read(&d))
    };
    let (m1, d1) = run("5", "1");
    let (m2, d2) = run("5", "2");
    let (m3, d3) = run("6", "3");
    assert_eq!(m1, m2);
    assert_eq!(d1, d2);
    // The paper's profile has no motion noise, so the motion does not depend on the seed;
    // the sensor noise does.
    assert_eq!(m1, m3);
    assert_ne!(d1, d3);
    let text = String::from_utf8(m1).unwrap();
    assert!(text.lines().nth(1).unwrap().ends_with(",-1,0.5,2"));
}

#[test]
fn profile_file_and_flags() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "l.csv", PAPER_LAYOUT);
    write(
        dir.path(),
        "p.toml",
        "samples = 50\ndt = 0.01\nintegrator = \"exact\"\n[ang_accel_z]\nkind = \"constant\"\nvalue = 2.0\n",
    );
    let out = gyrofree(
        &[
            "simulate",
            "--layout",
            "l.csv",
            "--profile",
            "p.toml",
            "--samples",
            "11",
            "--motion",
            "m.csv",
            "--data",
            "d.csv",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let motion = formats::read_motion(dir.path().join("m.csv")).unwrap();
    assert_eq!(motion.t.len(), 11);
    // Ω_z = 2 t exactly; at t = 0.1, Ω_z = 0.2; the sensor at 0.3 e_x along e_y reads 0.3·Ω̇_z.
    assert!((motion.motion[10].ang_rate.z - 0.2).abs() < 1e-15);
    let layout = formats::read_layout(dir.path().join("l.csv"))
        .unwrap()
        .layout;
    let data = formats::read_data(dir.path().join("d.csv"), &layout, Default::default()).unwrap();
    assert!((data.rows[3][0] - 0.6).abs() < 1e-15);
}

#[test]
fn bad_input_exits_2_with_one_sentence() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "l.csv", PAPER_LAYOUT);
    write(d, "zero.csv", "name,x,y,z,dx,dy,dz\na1,0.3,0,0,0,0,0\n");
    write(
        d,
        "dup.csv",
        "name,x,y,z,dx,dy,dz\na1,0.3,0,0,0,1,0\na1,0,0.3,0,1,0,0\n",
    );
    write(d, "nocol.csv", "name,x,y,z,dx,dy\na1,0.3,0,0,0,1\n");
    write(
        d,
        "garbage.csv",
        "name,x,y,z,dx,dy,dz\na1,0.3,abc,0,0,1,0\n",
    );
    write(d, "short.csv", "name,x,y,z,dx,dy,dz\na1,0.3,0,0,0,1\n");
    write(
        d,
        "bad.toml",
        "samples = 10\n[accel_x]\nkind = \"wobble\"\n",
    );
    let sim = |layout: &str, extra: &[&str]| {
        let mut a = vec![
            "simulate", "--layout", layout, "--motion", "m.csv", "--data", "d.csv",
        ];
        a.extend_from_slice(extra);
        gyrofree(&a, d)
    };
    assert_bad_input(&sim("missing.csv", &["--paper"]), "cannot read missing.csv");
    assert_bad_input(
        &sim("zero.csv", &["--paper"]),
        "zero.csv, line 2, column 'dx'",
    );
    assert_bad_input(
        &sim("dup.csv", &["--paper"]),
        "duplicate sensor name 'a1' (first on line 2)",
    );
    assert_bad_input(&sim("nocol.csv", &["--paper"]), "no column 'dz'");
    assert_bad_input(
        &sim("garbage.csv", &["--paper"]),
        "line 2, column 'y': 'abc' is not a number",
    );
    assert_bad_input(
        &sim("short.csv", &["--paper"]),
        "line 2: 6 fields where the header has 7",
    );
    assert_bad_input(&sim("l.csv", &["--paper", "--samples", "-3"]), "at least 1");
    assert_bad_input(&sim("l.csv", &["--paper", "--samples", "0"]), "at least 1");
    assert_bad_input(&sim("l.csv", &["--paper", "--dt", "0"]), "positive");
    assert_bad_input(&sim("l.csv", &["--paper", "--noise", "-1"]), "non-negative");
    assert_bad_input(
        &sim("l.csv", &["--paper", "--initial-rate", "1,2"]),
        "three",
    );
    assert_bad_input(&sim("l.csv", &[]), "--paper");
    assert_bad_input(
        &sim("l.csv", &["--profile", "bad.toml"]),
        "bad.toml, line 3",
    );
    assert_bad_input(
        &sim("l.csv", &["--profile", "nothere.toml"]),
        "cannot read nothere.toml",
    );
    let out = sim("l.csv", &["--paper", "--integrator", "exact"]);
    assert_bad_input(&out, "closed-form integral");
}
