//! `gyrofree calibrate` end to end: data generated with the library, the binary run on files,
//! the calibrated layout read back; bad input exits 2 with one sentence.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::bin;

use kinematics::{Layout, Sensor, Vec3};
use simgen::{MotionOptions, MotionProfile, SensorNoise, generate_motion, sensor_outputs};

fn truth() -> Layout {
    Layout::new(vec![
        Sensor::with_errors("a1", Vec3::new(0.3, 0.0, 0.0), Vec3::y(), 0.05, 1.01).unwrap(),
        Sensor::with_errors(
            "a2",
            Vec3::new(0.0, 0.2, 0.1),
            Vec3::new(0.0, -0.3, 1.0),
            -0.02,
            0.99,
        )
        .unwrap(),
    ])
    .unwrap()
}

fn nominal() -> Layout {
    Layout::new(vec![
        Sensor::new(
            "a1",
            Vec3::new(0.31, 0.008, 0.014),
            Vec3::new(-0.05, 1.0, 0.03),
        )
        .unwrap(),
        Sensor::new(
            "a2",
            Vec3::new(0.01, 0.19, 0.11),
            Vec3::new(0.02, -0.25, 1.0),
        )
        .unwrap(),
    ])
    .unwrap()
}

/// Writes nominal layout, motion and data files into `dir`; returns their paths.
fn files(dir: &Path, noise: f64) -> (PathBuf, PathBuf, PathBuf) {
    let rec = generate_motion(
        &MotionProfile::random_sines(4, 3, 3.0, 4.0, 2.0),
        &MotionOptions {
            samples: 150,
            dt: 0.05,
            initial_rate: Vec3::new(1.0, -0.7, 0.5),
            ..MotionOptions::paper()
        },
    )
    .unwrap();
    let noise = if noise > 0.0 {
        SensorNoise::Gaussian { sigma: noise }
    } else {
        SensorNoise::None
    };
    let rows = sensor_outputs(&truth(), &rec.motion, noise, 1);
    let (l, m, d) = (
        dir.join("nominal.csv"),
        dir.join("motion.csv"),
        dir.join("data.csv"),
    );
    let mut buf = Vec::new();
    formats::write_layout(&mut buf, &nominal(), false, None).unwrap();
    std::fs::write(&l, buf).unwrap();
    let mut mw = formats::MotionWriter::new(Vec::new(), &[]).unwrap();
    for (t, x) in rec.t.iter().zip(&rec.motion) {
        mw.write(*t, x, &[]).unwrap();
    }
    std::fs::write(&m, mw.finish().unwrap()).unwrap();
    let mut dw = formats::DataWriter::new(Vec::new(), ["a1", "a2"]).unwrap();
    for (t, r) in rec.t.iter().zip(&rows) {
        dw.write(*t, r).unwrap();
    }
    std::fs::write(&d, dw.finish().unwrap()).unwrap();
    (l, m, d)
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn exact_data_give_the_true_layout_with_bias_and_scale() {
    let dir = tempfile::tempdir().unwrap();
    let (l, m, d) = files(dir.path(), 0.0);
    let out = dir.path().join("cal.csv");
    let o = run(&[
        "calibrate",
        "--layout",
        s(&l),
        "--data",
        s(&d),
        "--motion",
        s(&m),
        "--bias",
        "--scale",
        "-o",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("sensor a1") && text.contains("sensor a2"),
        "{text}"
    );
    assert!(text.contains("converged") && text.contains("1-σ"), "{text}");
    let cal = formats::read_layout(&out).unwrap().layout;
    for (c, t) in cal.sensors().iter().zip(truth().sensors()) {
        // The written layout round-trips f64 exactly; exact data give the truth to rounding.
        assert!((c.position() - t.position()).norm() < 1e-10);
        assert!((c.direction() - t.direction()).norm() < 1e-10);
        assert!((c.bias() - t.bias()).abs() < 1e-10);
        assert!((c.scale() - t.scale()).abs() < 1e-10);
    }
}

#[test]
fn rows_and_methods_select_samples() {
    let dir = tempfile::tempdir().unwrap();
    let (l, m, d) = files(dir.path(), 0.01);
    let out = dir.path().join("cal.csv");
    for (rows, method) in [("0..30", "gn"), ("120..", "lm"), ("..150", "gn")] {
        let o = run(&[
            "calibrate",
            "--layout",
            s(&l),
            "--data",
            s(&d),
            "--motion",
            s(&m),
            "--rows",
            rows,
            "--method",
            method,
            "-o",
            s(&out),
        ]);
        assert!(
            o.status.success(),
            "{rows}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let text = String::from_utf8_lossy(&o.stdout);
        let (a, b) = rows.split_once("..").unwrap();
        let n = b.parse::<usize>().unwrap_or(150) - a.parse::<usize>().unwrap_or(0);
        assert!(text.contains(&format!("{n} samples")), "{text}");
        let cal = formats::read_layout(&out).unwrap().layout;
        // 1-cm nominal errors, 0.01 m/s² noise: the estimate is within a few mm of the truth.
        for (c, t) in cal.sensors().iter().zip(truth().sensors()) {
            assert!((c.position() - t.position()).norm() < 0.05, "{rows}");
        }
    }
}

fn assert_bad_input(o: &Output, needle: &str) {
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(needle), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one sentence: {err}");
    assert!(!err.contains("panicked"));
}

#[test]
fn bad_input_exits_2_with_one_sentence() {
    let dir = tempfile::tempdir().unwrap();
    let (l, m, d) = files(dir.path(), 0.0);
    let out = dir.path().join("cal.csv");
    let base = |extra: &[&str], l: &Path, m: &Path, d: &Path| {
        let mut a = vec![
            "calibrate",
            "--layout",
            s(l),
            "--data",
            s(d),
            "--motion",
            s(m),
            "-o",
            s(&out),
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        a.extend(extra.iter().map(|x| x.to_string()));
        bin().args(&a).output().unwrap()
    };

    // Motion shorter than the data.
    let text = std::fs::read_to_string(&m).unwrap();
    let short: Vec<&str> = text.lines().take(100).collect();
    let m_short = dir.path().join("short.csv");
    std::fs::write(&m_short, short.join("\n") + "\n").unwrap();
    assert_bad_input(&base(&[], &l, &m_short, &d), "samples");

    // Same length, different times.
    let shifted: String = text
        .lines()
        .enumerate()
        .map(|(i, line)| {
            if i == 5 {
                let (_, rest) = line.split_once(',').unwrap();
                format!("0.2123,{rest}\n")
            } else {
                format!("{line}\n")
            }
        })
        .collect();
    let m_shift = dir.path().join("shift.csv");
    std::fs::write(&m_shift, shifted).unwrap();
    assert_bad_input(&base(&[], &l, &m_shift, &d), "same times");

    // A non-finite value in the data.
    let dtext = std::fs::read_to_string(&d).unwrap();
    let bad: String = dtext
        .lines()
        .enumerate()
        .map(|(i, line)| {
            if i == 3 {
                format!("{},nan,1\n", line.split(',').next().unwrap())
            } else {
                format!("{line}\n")
            }
        })
        .collect();
    let d_bad = dir.path().join("nan.csv");
    std::fs::write(&d_bad, bad).unwrap();
    assert_bad_input(&base(&[], &l, &m, &d_bad), "finite");

    // A nominal sensor whose position is parallel to its direction.
    let l_par = dir.path().join("parallel.csv");
    std::fs::write(
        &l_par,
        "name,x,y,z,dx,dy,dz\na1,0.1,0.2,0.3,1,2,3\na2,0,0.2,0.1,0,-0.3,1\n",
    )
    .unwrap();
    assert_bad_input(&base(&[], &l_par, &m, &d), "parallel");

    // A window without enough rotation, too few rows, a range outside the file.
    assert_bad_input(&base(&["--rows", "0..3"], &l, &m, &d), "unknowns");
    assert_bad_input(&base(&["--rows", "100..200"], &l, &m, &d), "outside");
    assert_bad_input(&base(&["--rows", "5..2"], &l, &m, &d), "empty");
}

#[test]
fn help_shows_an_example() {
    let o = run(&["calibrate", "--help"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("Example:"));
}

#[test]
fn a_noise_column_is_used_as_the_known_noise_level() {
    let dir = tempfile::tempdir().unwrap();
    let (_, m, d) = files(dir.path(), 0.01);
    let l = dir.path().join("nominal_noise.csv");
    let mut buf = Vec::new();
    formats::write_layout(&mut buf, &nominal(), false, Some(&[0.02, 0.0])).unwrap();
    std::fs::write(&l, buf).unwrap();
    let out = dir.path().join("cal.csv");
    let o = run(&[
        "calibrate",
        "--layout",
        s(&l),
        "--data",
        s(&d),
        "--motion",
        s(&m),
        "--bias",
        "--scale",
        "-o",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    // a1 declares 0.02; a2 declares 0 (unknown), so its σ is estimated (≈ 0.01).
    assert!(text.contains("noise σ   2.000e-2"), "{text}");
    assert_eq!(text.matches("noise σ").count(), 2, "{text}");
}

/// `calibrate` questions times in milliseconds as `reconstruct` does (`crate::plausible`), in
/// the motion file and in the data file, each named; the run goes on and gives the same
/// calibration (it uses the samples, not their times).
#[test]
fn times_in_milliseconds_are_questioned_in_both_files() {
    let dir = tempfile::tempdir().unwrap();
    let (l, m, d) = files(dir.path(), 0.0);
    let calibrate = |motion: &Path, data: &Path, out: &Path| {
        run(&[
            "calibrate",
            "--layout",
            s(&l),
            "--data",
            s(data),
            "--motion",
            s(motion),
            "-o",
            s(out),
        ])
    };
    let (seconds, ms) = (dir.path().join("s.csv"), dir.path().join("ms.csv"));
    let o = calibrate(&m, &d, &seconds);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !String::from_utf8_lossy(&o.stderr).contains("warning"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // Both files with t × 1000 (0.05 s apart: 50 "s").
    let scaled = |src: &Path, name: &str| {
        let text = std::fs::read_to_string(src).unwrap();
        let mut out = String::new();
        for (i, line) in text.lines().enumerate() {
            if i == 0 {
                out.push_str(line);
            } else {
                let (t, rest) = line.split_once(',').unwrap();
                let t: f64 = t.parse().unwrap();
                out.push_str(&format!("{},{rest}", t * 1000.0));
            }
            out.push('\n');
        }
        let p = dir.path().join(name);
        std::fs::write(&p, out).unwrap();
        p
    };
    let (m_ms, d_ms) = (scaled(&m, "motion_ms.csv"), scaled(&d, "data_ms.csv"));
    let o = calibrate(&m_ms, &d_ms, &ms);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let advice =
        "s apart: t is read in seconds (if the logger wrote milliseconds, divide t by 1000)";
    for f in [&m_ms, &d_ms] {
        let warning = format!(
            "gyrofree: warning: {}: the first two samples are 50 {advice}",
            f.display()
        );
        assert!(err.contains(&warning), "no '{warning}' in {err}");
    }
    assert_eq!(err.lines().count(), 2, "{err}");
    assert_eq!(
        std::fs::read(&seconds).unwrap(),
        std::fs::read(&ms).unwrap()
    );
}
