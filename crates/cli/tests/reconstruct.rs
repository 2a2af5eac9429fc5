//! `gyrofree reconstruct` end to end: a simulated record reconstructed exactly, streaming
//! output with diagnostics, and every kind of bad input exiting 2 with one sentence.

mod common;

use std::path::Path;
use std::process::Output;

use common::gyrofree;

use formats::{DataWriter, read_motion, write_layout};
use kinematics::{Layout, Motion, Sensor, Vec3};
use simgen::{Integrator, MotionOptions, MotionProfile, generate_motion};

fn assert_bad_input(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.contains("warning")).collect();
    assert_eq!(lines.len(), 1, "one sentence: {err}");
    assert!(err.contains(needle), "'{needle}' not in: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Writes `l.csv` and `d.csv` for a 10-sensor layout and a smooth 500-sample record; returns
/// the true motion.
fn setup(dir: &Path) -> (Layout, Vec<(f64, Motion)>) {
    let layout = simgen::random_layout(10, 0.3, 5);
    let opts = MotionOptions {
        samples: 500,
        dt: 2e-3,
        initial_rate: Vec3::new(1.0, -2.0, 0.5),
        integrator: Integrator::Exact,
        seed: 9,
        ..MotionOptions::default()
    };
    let rec = generate_motion(&MotionProfile::random_sines(9, 3, 10.0, 20.0, 2.0), &opts).unwrap();
    let mut f = std::fs::File::create(dir.join("l.csv")).unwrap();
    write_layout(&mut f, &layout, false, None).unwrap();
    let mut w = DataWriter::new(
        std::fs::File::create(dir.join("d.csv")).unwrap(),
        layout.names(),
    )
    .unwrap();
    for (t, m) in rec.t.iter().zip(&rec.motion) {
        w.write(*t, &layout.outputs(m)).unwrap();
    }
    w.finish().unwrap();
    (layout, rec.t.into_iter().zip(rec.motion).collect())
}

#[test]
fn reconstructs_a_simulated_record_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let (_, truth) = setup(dir.path());
    for solver in ["auto", "pencil"] {
        let out = gyrofree(
            &[
                "reconstruct",
                "--layout",
                "l.csv",
                "--data",
                "d.csv",
                "--solver",
                solver,
                "--initial-rate",
                "1,-2,0.5",
                "-o",
                "m.csv",
            ],
            dir.path(),
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(out.stderr.is_empty(), "no warning with an initial rate");
        let got = read_motion(dir.path().join("m.csv")).unwrap();
        assert_eq!(got.motion.len(), truth.len());
        for ((t, m), (tt, mt)) in got.t.iter().zip(&got.motion).zip(&truth) {
            assert_eq!(t, tt);
            // Exact data, |Ω| of a few rad/s: 1e-8 absolute is far above rounding.
            assert!((m.ang_rate - mt.ang_rate).norm() < 1e-8, "t={t}");
            assert!((m.ang_accel - mt.ang_accel).norm() < 1e-7, "t={t}");
            assert!((m.accel - mt.accel).norm() < 1e-7, "t={t}");
        }
        let text = std::fs::read_to_string(dir.path().join("m.csv")).unwrap();
        let header = text.lines().next().unwrap();
        assert!(
            header.ends_with("ang_rate_z,branches,separation"),
            "{header}"
        );
        let first = text.lines().nth(1).unwrap();
        assert_eq!(
            first.split(',').nth(10),
            Some("2"),
            "N = 10: one ± pair: {first}"
        );
    }
}

#[test]
fn warns_without_initial_rate_and_accepts_both_negative_spellings() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let run = |extra: &[&str]| {
        let mut args = vec![
            "reconstruct",
            "--layout",
            "l.csv",
            "--data",
            "d.csv",
            "-o",
            "m.csv",
        ];
        args.extend(extra);
        let out = gyrofree(&args, dir.path());
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(out.status.success(), "{err}");
        err
    };
    // A per-sample solver takes the first sample's branch by its rule: the sign is a convention.
    let err = run(&["--solver", "auto"]);
    assert!(
        err.contains("warning") && err.contains("convention"),
        "{err}"
    );
    // The default smoother decides the sign by likelihood and says how; no warning then.
    let err = run(&[]);
    assert!(
        err.contains("smoother: sign: started from") && !err.contains("warning"),
        "{err}"
    );
    for flag in [
        vec!["--initial-rate", "-1,2,3"],
        vec!["--initial-rate=-1,2,3"],
    ] {
        let mut args = vec![
            "reconstruct",
            "--layout",
            "l.csv",
            "--data",
            "d.csv",
            "-o",
            "n.csv",
        ];
        args.extend(flag);
        let out = gyrofree(&args, dir.path());
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn bad_input_exits_2_with_one_sentence() {
    let dir = tempfile::tempdir().unwrap();
    let (layout, _) = setup(dir.path());
    let d = std::fs::read_to_string(dir.path().join("d.csv")).unwrap();
    let run = |data: &str, extra: &[&str]| {
        std::fs::write(dir.path().join("bad.csv"), data).unwrap();
        let mut args = vec![
            "reconstruct",
            "--layout",
            "l.csv",
            "--data",
            "bad.csv",
            "--initial-rate",
            "1,-2,0.5",
            "-o",
            "m.csv",
        ];
        args.extend_from_slice(extra);
        gyrofree(&args, dir.path())
    };
    // A column for a sensor the layout lacks.
    let extra_col = d
        .replacen("a10", "a10,zz", 1)
        .replace('\n', ",0\n")
        .replacen(",0\n", "\n", 1);
    assert_bad_input(&run(&extra_col, &[]), "zz");
    // A layout sensor without a column.
    let missing = d.replacen(",a10", ",b10", 1);
    assert_bad_input(&run(&missing, &[]), "a10");
    // NaN in a cell.
    let mut lines: Vec<String> = d.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[5].split(',').map(String::from).collect();
    cells[3] = "NaN".into();
    lines[5] = cells.join(",");
    assert_bad_input(&run(&(lines.join("\n") + "\n"), &[]), "finite");
    // Non-increasing t.
    let mut lines: Vec<String> = d.lines().map(String::from).collect();
    lines.swap(7, 8);
    assert_bad_input(&run(&(lines.join("\n") + "\n"), &[]), "does not increase");
    // An initial rate that is not three numbers.
    std::fs::write(dir.path().join("bad.csv"), &d).unwrap();
    let out = gyrofree(
        &[
            "reconstruct",
            "--layout",
            "l.csv",
            "--data",
            "bad.csv",
            "--initial-rate",
            "1,2",
            "-o",
            "m.csv",
        ],
        dir.path(),
    );
    assert_bad_input(&out, "three");
    // An unknown solver.
    assert_bad_input(&run(&d, &["--solver", "nope"]), "unknown solver");
    // A rank-deficient layout: every sensor at the origin.
    let flat = Layout::new(
        layout
            .sensors()
            .iter()
            .map(|s| Sensor::new(s.name(), Vec3::zeros(), s.direction()).unwrap())
            .collect(),
    )
    .unwrap();
    let mut f = std::fs::File::create(dir.path().join("l.csv")).unwrap();
    write_layout(&mut f, &flat, false, None).unwrap();
    assert_bad_input(&run(&d, &[]), "rank");
}

/// Columns that name no layout sensor (a logger's sample index first, a text status last) are
/// refused with the flag that allows them named; with `--ignore-extra-columns` the file reads as
/// the clean one: the motion written is the same byte for byte.
#[test]
fn extra_columns_are_refused_or_ignored_on_request() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let d = std::fs::read_to_string(dir.path().join("d.csv")).unwrap();
    let mut extra = String::new();
    for (k, line) in d.lines().enumerate() {
        if line.starts_with('#') {
            extra.push_str(line);
        } else if k == 0 || line.starts_with('t') {
            extra.push_str(&format!("index,{line},status"));
        } else {
            extra.push_str(&format!("{k},{line},ok"));
        }
        extra.push('\n');
    }
    assert!(extra.contains("index,t,"), "{}", &extra[..200]);
    std::fs::write(dir.path().join("x.csv"), &extra).unwrap();
    let run = |data: &str, out: &str, flag: &[&str]| {
        let mut args = vec![
            "reconstruct",
            "--layout",
            "l.csv",
            "--data",
            data,
            "--initial-rate",
            "1,-2,0.5",
            "-o",
            out,
        ];
        args.extend_from_slice(flag);
        gyrofree(&args, dir.path())
    };
    let refused = run("x.csv", "mx.csv", &[]);
    assert_bad_input(&refused, "column 'index' names no sensor of the layout");
    assert_bad_input(&refused, "--ignore-extra-columns");
    assert!(!dir.path().join("mx.csv").exists());
    for (data, out, flag) in [
        ("d.csv", "md.csv", &[][..]),
        ("x.csv", "mx.csv", &["--ignore-extra-columns"][..]),
    ] {
        let o = run(data, out, flag);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let clean = std::fs::read(dir.path().join("md.csv")).unwrap();
    assert!(clean.len() > 1000);
    assert_eq!(std::fs::read(dir.path().join("mx.csv")).unwrap(), clean);
}

/// With a noise level, a `crb_rate` column holds the Cramér–Rao bound on Ω at each estimate:
/// it must equal the library's bound at the true rate (the record is exact, so the estimate is
/// the truth to ~1e-9 and the bound is smooth in Ω).
#[test]
fn noise_sigma_adds_the_cramer_rao_column() {
    let dir = tempfile::tempdir().unwrap();
    let (layout, truth) = setup(dir.path());
    let out = gyrofree(
        &[
            "reconstruct",
            "--layout",
            "l.csv",
            "--data",
            "d.csv",
            "--initial-rate",
            "1,-2,0.5",
            // A per-sample solver: the default smoother writes its posterior σ instead.
            "--solver",
            "auto",
            "--noise-sigma",
            "0.01",
            "-o",
            "m.csv",
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.path().join("m.csv")).unwrap();
    let mut lines = text.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .ends_with(",branches,separation,crb_rate")
    );
    let model = recon::crb::CrbModel::uniform(&layout, 0.01).unwrap();
    for ((_, m), line) in truth.iter().zip(lines).step_by(50) {
        let bound: f64 = line.rsplit(',').next().unwrap().parse().unwrap();
        let expect = model.rate_bound(&m.ang_rate);
        assert!(
            bound > 0.0 && (bound - expect).abs() <= 1e-6 * expect,
            "{bound} vs {expect}"
        );
    }
}
