//! End to end on the in-repo excerpt of the real MIMU4444BT recording: `import mimu4444bt`,
//! `calibrate-array` on the still poses and `evaluate` on the motion against the gyroscopes;
//! `reconstruct` with the clocks of a calibrated layout.

mod common;

use std::path::Path;

use common::{calibrated, gyrofree, imported, ok};

use arrays::estimator::{RecordOptions, Timing, reconstruct_record};
use arrays::layout::read_array_layout;
use formats::{DataMatch, read_data};

fn json_number(text: &str, key: &str) -> f64 {
    let at = text.find(&format!("\"{key}\":")).expect(key);
    let rest = &text[at + key.len() + 3..];
    let end = rest.find([',', '\n']).unwrap();
    rest[..end].trim().parse().expect(key)
}

/// A reference that covers only the still start (no sample above `--fast`): the statistics
/// on fast samples are undefined, so the table has dashes and the JSON nulls, never NaN, and
/// the reference is not reported as fitted.
#[test]
fn evaluate_without_fast_samples_says_so_instead_of_nan() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let reference = std::fs::read_to_string(d.join("imp/reference.csv")).unwrap();
    let still: String = reference
        .lines()
        .take(100)
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(d.join("still.csv"), still).unwrap();
    let out = gyrofree(
        &[
            "evaluate",
            "--layout",
            "imp/layout.csv",
            "--data",
            "imp/data.csv",
            "--reference",
            "still.csv",
            "--json",
            "e.json",
        ],
        d,
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!stdout.contains("NaN"), "{stdout}");
    assert!(stdout.contains("none with |Ω| > 5 rad/s"), "{stdout}");
    assert!(stdout.contains("reference not fitted"), "{stdout}");
    let j = std::fs::read_to_string(d.join("e.json")).unwrap();
    assert!(!j.contains("NaN"), "{j}");
    for key in ["median_fast", "p90_fast", "sign_agreement", "crb_fast"] {
        assert!(j.contains(&format!("\"{key}\": null")), "{key}: {j}");
    }
    assert!(j.contains("\"reference_delay\": null"), "{j}");
    assert!(json_number(&j, "median_all").is_finite(), "{j}");
}

/// A data file of one or two rows is evaluated without a NaN on stdout or in the JSON: the
/// recursive estimator's tuning has no fast sample to tune the jerk on, and the model line
/// says so (it had printed "jerk NaN rad²/s⁵ from 0 fast samples").
#[test]
fn evaluate_on_a_record_of_one_or_two_rows_prints_no_nan() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let data = std::fs::read_to_string(d.join("imp/data.csv")).unwrap();
    for rows in [1, 2] {
        let short: String = data
            .lines()
            .take(1 + rows)
            .map(|l| l.to_owned() + "\n")
            .collect();
        std::fs::write(d.join("short.csv"), short).unwrap();
        let stdout = ok(&gyrofree(
            &[
                "evaluate",
                "--layout",
                "imp/layout.csv",
                "--data",
                "short.csv",
                "--reference",
                "imp/reference.csv",
                "--json",
                "e.json",
            ],
            d,
        ));
        assert!(!stdout.contains("NaN"), "{rows} rows: {stdout}");
        assert!(
            stdout.contains("too few to tune the jerk"),
            "{rows} rows: {stdout}"
        );
        assert!(
            stdout.contains(&format!("evaluated {rows} samples")),
            "{stdout}"
        );
        let j = std::fs::read_to_string(d.join("e.json")).unwrap();
        assert!(!j.contains("NaN"), "{rows} rows: {j}");
    }
}

#[test]
fn import_calibrate_and_evaluate_the_real_excerpt() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    for f in ["layout.csv", "data.csv", "reference.csv"] {
        assert!(d.join("imp").join(f).is_file(), "{f}");
    }
    let layout = std::fs::read_to_string(d.join("imp/layout.csv")).unwrap();
    assert!(layout.lines().next().unwrap().contains(",unit"));
    assert_eq!(layout.lines().count(), 25);
    // Calibrate on the still poses (t < 191.9 s of the excerpt), statics only.
    let out = gyrofree(
        &[
            "calibrate-array",
            "--layout",
            "imp/layout.csv",
            "--data",
            "imp/data.csv",
            "--reference",
            "imp/reference.csv",
            "--until",
            "192",
            "--no-timing",
            "-o",
            "cal.csv",
            "--params",
            "params.csv",
        ],
        d,
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("static fit on 8 poses"), "{stdout}");
    assert!(stdout.contains("held-out check"), "{stdout}");
    let params = std::fs::read_to_string(d.join("params.csv")).unwrap();
    // 24 axes × (3 gains + bias) + header.
    assert_eq!(params.lines().count(), 97);
    // Evaluate nominal and calibrated on the motion after a 1-s gap.
    let mut medians = Vec::new();
    for (layout, json) in [("imp/layout.csv", "nominal.json"), ("cal.csv", "cal.json")] {
        let out = gyrofree(
            &[
                "evaluate",
                "--layout",
                layout,
                "--data",
                "imp/data.csv",
                "--reference",
                "imp/reference.csv",
                "--from",
                "193",
                "--json",
                json,
                "--svg-dir",
                "svg",
            ],
            d,
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let j = std::fs::read_to_string(d.join(json)).unwrap();
        assert!(json_number(&j, "fast_samples") > 100.0, "{j}");
        let crb = json_number(&j, "crb_fast");
        assert!(crb > 0.0 && crb < 0.5, "{j}");
        medians.push((
            json_number(&j, "median_fast"),
            json_number(&j, "relative_fast"),
            json_number(&j, "sign_agreement"),
        ));
    }
    assert!(d.join("svg/omega.svg").is_file() && d.join("svg/error.svg").is_file());
    // A --from after the record names the file that ends first (it had blamed the reference
    // for finding nothing to score); a --from that is not a finite time is refused.
    for (from, said) in [
        ("1e308", "after the last sample of imp/data.csv"),
        ("nan", "is not a finite number"),
    ] {
        let out = gyrofree(
            &[
                "evaluate",
                "--layout",
                "cal.csv",
                "--data",
                "imp/data.csv",
                "--reference",
                "imp/reference.csv",
                &format!("--from={from}"),
                "--json",
                "late.json",
            ],
            d,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(said) && err.lines().count() == 1, "{err}");
        assert!(!d.join("late.json").exists());
    }
    // Measured on this excerpt with the default estimator (the smoother's sign, the per-sample
    // model's value): nominal 2.19 rad/s (10.2 %), calibrated 2.03 rad/s (8.6 %), sign 97.5 %
    // for both (the per-segment sign rule of a per-sample solver gave 94–95 %). The static
    // calibration must help by at least 5 % and stay below 10 %; the sign must stay above the
    // old rule's.
    let (nominal, cal) = (medians[0], medians[1]);
    assert!(cal.0 < 0.95 * nominal.0, "{medians:?}");
    assert!(cal.1 < 0.10, "{medians:?}");
    assert!(cal.2 > 0.96, "{medians:?}");
}

#[test]
fn bad_inputs_are_one_sentence_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("junk.bin"), [0xAAu8; 300]).unwrap();
    let out = gyrofree(&["import", "mimu4444bt", "junk.bin", "--out", "imp"], d);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("gyrofree: junk.bin: "), "{err}");
    assert!(!d.join("imp/layout.csv").exists());
    let out = gyrofree(
        &[
            "evaluate",
            "--layout",
            "no.csv",
            "--data",
            "no.csv",
            "--reference",
            "r.csv",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(2));
}

/// The value of `owner,parameter` in a `calibrate-array --params` CSV.
fn param(text: &str, owner: &str, name: &str) -> f64 {
    text.lines()
        .find_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c.len() >= 3 && c[0] == owner && c[1] == name).then(|| c[2].parse().unwrap())
        })
        .unwrap_or_else(|| panic!("no {owner},{name} in\n{text}"))
}

#[test]
fn evaluate_applies_the_calibrated_reference_map() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    // The still poses and the first half of the excerpt's motion (t ≈ 192–202 s): the dynamic
    // fit gives the reference's rotation and delay (no clocks: 5 s of motion are too few).
    let out = gyrofree(
        &[
            "calibrate-array",
            "--layout",
            "imp/layout.csv",
            "--data",
            "imp/data.csv",
            "--reference",
            "imp/reference.csv",
            "--until",
            "197",
            "--no-timing",
            "-o",
            "cal.csv",
            "--params",
            "params.csv",
        ],
        d,
    );
    ok(&out);
    let params = std::fs::read_to_string(d.join("params.csv")).unwrap();
    // The units' rotations (on by default): a row per unit and component, their mean zero
    // (the gauge), and the calibrated directions are the static ones turned by them — checked
    // against a calibration with --no-unit-rotations (the same static fit) by Rodrigues'
    // formula.
    let layout = read_array_layout(d.join("cal.csv")).unwrap();
    let units = layout.units();
    let theta: Vec<[f64; 3]> = units
        .iter()
        .map(|(u, _)| ["rotation_x", "rotation_y", "rotation_z"].map(|c| param(&params, u, c)))
        .collect();
    for c in 0..3 {
        let sum: f64 = theta.iter().map(|t| t[c]).sum();
        let scale: f64 = theta.iter().map(|t| t[c].abs()).sum();
        assert!(
            sum.abs() < 1e-9 * scale,
            "component {c}: sum {sum} of {scale}"
        );
    }
    let plain_args = [
        "calibrate-array",
        "--layout",
        "imp/layout.csv",
        "--data",
        "imp/data.csv",
        "--reference",
        "imp/reference.csv",
        "--until",
        "197",
        "--no-timing",
        "--no-unit-rotations",
        "-o",
        "plain.csv",
        "--params",
        "plain_params.csv",
    ];
    ok(&gyrofree(&plain_args, d));
    let plain_params = std::fs::read_to_string(d.join("plain_params.csv")).unwrap();
    assert!(!plain_params.contains("imu1,rotation_x"), "{plain_params}");
    let plain = read_array_layout(d.join("plain.csv")).unwrap();
    for (k, (_, members)) in units.iter().enumerate() {
        let t = theta[k];
        let angle = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
        let axis = [t[0] / angle, t[1] / angle, t[2] / angle];
        for &j in members {
            let v = plain.layout.sensors()[j].direction();
            let v = [v.x, v.y, v.z];
            let dot = axis[0] * v[0] + axis[1] * v[1] + axis[2] * v[2];
            let cross = [
                axis[1] * v[2] - axis[2] * v[1],
                axis[2] * v[0] - axis[0] * v[2],
                axis[0] * v[1] - axis[1] * v[0],
            ];
            let got = layout.layout.sensors()[j].direction();
            for c in 0..3 {
                let want = v[c] * angle.cos()
                    + cross[c] * angle.sin()
                    + axis[c] * dot * (1.0 - angle.cos());
                // The layout file keeps every digit (shortest round trip): rounding only.
                assert!((got[c] - want).abs() < 1e-12, "axis {j}: {got} vs {want}");
            }
        }
    }
    let rot = [
        param(&params, "reference", "rotation_x"),
        param(&params, "reference", "rotation_y"),
        param(&params, "reference", "rotation_z"),
    ];
    let delay = param(&params, "reference", "delay");
    let args = |map: Option<&str>, json: &str| -> Vec<String> {
        let mut a: Vec<String> = [
            "evaluate",
            "--layout",
            "cal.csv",
            "--data",
            "imp/data.csv",
            "--reference",
            "imp/reference.csv",
            "--from",
            "198",
            "--json",
            json,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        if let Some(m) = map {
            a.extend(["--reference-map".to_string(), m.to_string()]);
        }
        a
    };
    let run = |a: Vec<String>| {
        let refs: Vec<&str> = a.iter().map(String::as_str).collect();
        gyrofree(&refs, d)
    };
    let out = run(args(Some("params.csv"), "mapped.json"));
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("reference map of the calibration"),
        "{stdout}"
    );
    let j = std::fs::read_to_string(d.join("mapped.json")).unwrap();
    // The map is applied as written, not fitted: the JSON carries the calibration's values
    // (both printed in Rust's shortest round-trip form, so equal to the last bit).
    let at = j.find("\"reference_rotation\": [").unwrap() + 23;
    let got: Vec<f64> = j[at..at + j[at..].find(']').unwrap()]
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    assert_eq!(got, rot.to_vec(), "{j}");
    assert_eq!(json_number(&j, "reference_delay"), delay, "{j}");
    // Against the fitted map on the same samples: a fit on the scored part can only lower the
    // error it minimises (to first order), so the mapped median is not the lower by more than
    // the fit's outlier rule allows; both are finite and sensible.
    ok(&run(args(None, "fitted.json")));
    let f = std::fs::read_to_string(d.join("fitted.json")).unwrap();
    let (m_map, m_fit) = (
        json_number(&j, "median_fast"),
        json_number(&f, "median_fast"),
    );
    assert!(
        m_map.is_finite() && m_fit.is_finite() && m_map > 0.0,
        "{j}\n{f}"
    );
    assert_ne!(
        json_number(&f, "reference_delay"),
        delay,
        "the fitted delay is the held-out part's own"
    );
    // A params file without the reference rows (a calibration without a dynamic fit) is an
    // input error in one sentence.
    std::fs::write(
        d.join("static.csv"),
        "owner,parameter,value,sigma,unit\nimu1_x,bias,0.1,0.01,m/s²\n",
    )
    .unwrap();
    let out = run(args(Some("static.csv"), "x.json"));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no row 'reference,rotation_x'"), "{err}");
    assert!(!d.join("x.json").exists());
}

/// Rows of a motion CSV: header and numbers.
fn motion_rows(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

/// The layout written by `calibrate-array` carries a clock per unit; `reconstruct` with it
/// gives, bit for bit, the library's timing-aware reconstruction of the record (the same route
/// as `evaluate`), with the units' offset spread in its column (within one clock period);
/// `--no-clocks` falls back to the default estimator; a timing table without a column for
/// every unit is refused with exit code 2 and nothing written.
#[test]
fn reconstruct_follows_the_clocks_of_a_calibrated_layout() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let out = calibrated(d);
    let cal = read_array_layout(d.join("cal.csv")).unwrap();
    assert!(cal.has_clocks(), "calibrate-array writes a clock per unit");
    // The clock fit's decisions are reported with their margins (on 10 s of motion they are
    // all ambiguous, and the line says so).
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find(|l| l.starts_with("clock decisions"))
        .unwrap_or_else(|| panic!("no line of the clock decisions in {stdout}"));
    assert!(line.matches(", ").count() >= 7, "{line}");
    assert!(line.contains("ambiguous beats: imu"), "{line}");
    // Too few phase blocks to estimate the phases' 1-σ: said, and written as inf, not NaN.
    assert!(!stdout.contains("NaN"), "{stdout}");
    assert!(
        stdout.contains("the clock phases' 1-σ are not estimated (written as inf)"),
        "{stdout}"
    );

    let out = gyrofree(
        &[
            "reconstruct",
            "--layout",
            "cal.csv",
            "--data",
            "imp/data.csv",
            "-o",
            "timed.csv",
        ],
        d,
    );
    ok(&out);
    assert!(String::from_utf8_lossy(&out.stderr).contains("timing-aware"));
    let (header, rows) = motion_rows(&d.join("timed.csv"));
    assert_eq!(&header[10..], ["cost", "offset_spread"]);

    let data = read_data(d.join("imp/data.csv"), &cal.layout, DataMatch::default()).unwrap();
    let clocks = cal.unit_clocks().into_iter().flatten().collect();
    let rec = reconstruct_record(
        &cal,
        &data.t,
        &data.rows,
        &Timing::Clocks(clocks),
        &RecordOptions::default(),
    )
    .unwrap();
    assert_eq!(rows.len(), rec.motion.len());
    let period = cal.unit_clocks()[0].unwrap().period;
    for (row, m) in rows.iter().zip(&rec.motion) {
        assert_eq!(&row[7..10], m.ang_rate.as_slice());
        assert_eq!(&row[4..7], m.ang_accel.as_slice());
        assert!(
            (0.0..=period).contains(&row[11]),
            "offset spread {}",
            row[11]
        );
    }
    assert!(rows.iter().any(|r| r[11] > 0.1 * period));

    ok(&gyrofree(
        &[
            "reconstruct",
            "--layout",
            "cal.csv",
            "--data",
            "imp/data.csv",
            "--no-clocks",
            "-o",
            "plain.csv",
        ],
        d,
    ));
    let (plain, _) = motion_rows(&d.join("plain.csv"));
    assert!(!plain.contains(&"offset_spread".to_string()));

    // A timing table without a unit's column, and from a spreadsheet: semicolons, or a
    // separator at the end of each line (read by formats::CsvTable, in its words).
    for (text, needle) in [
        ("t,imu1,imu2\n0,0,0\n", "no column 'imu3'"),
        (
            "t;imu1;imu2;imu3\n0;0;0;0\n",
            "partial.csv, line 1: the header 't;imu1;imu2;imu3' is one column whose names are \
             separated by ';'",
        ),
        (
            "t,imu1,imu2,imu3,\n0,0,0,0,\n",
            "partial.csv, line 1: header column 5 has no name (a separator at the end of the \
             line?)",
        ),
    ] {
        std::fs::write(d.join("partial.csv"), text).unwrap();
        let out = gyrofree(
            &[
                "reconstruct",
                "--layout",
                "cal.csv",
                "--data",
                "imp/data.csv",
                "--timing",
                "partial.csv",
                "-o",
                "never.csv",
            ],
            d,
        );
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{err}");
        assert!(!d.join("never.csv").exists());
    }
}

/// The unit positions of a layout file (first sensor of each unit, in the order of the units).
fn unit_positions(path: &Path) -> Vec<kinematics::Vec3> {
    let a = read_array_layout(path).unwrap();
    a.units()
        .iter()
        .map(|(_, m)| a.layout.sensors()[m[0]].position())
        .collect()
}

/// `calibrate-array --self-calibrate --hold-scale` on the excerpt (no reference): the
/// positions' shape moves and their scale about the nominal one stays exactly 1 (the
/// least-squares scale of the written shifts, [`scale_about`], at rounding level: the shifts
/// are written to 17 digits, the array spans 0.04 m, so 10⁻⁹ is far above the rounding and far
/// below the free fit's 1.1 % on this excerpt); the centroid stays (the gauge). The
/// unit rotations are fitted (the default) and written to --params, three per unit with a
/// positive 1-σ, their mean zero (the gauge: to 10⁻¹², the rows written to 17 digits and the
/// rotations about 10⁻² rad).
/// `--hold-scale` without `--self-calibrate` is refused with exit code 2.
#[test]
fn self_calibration_with_the_scale_held() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let out = gyrofree(
        &[
            "calibrate-array",
            "--layout",
            "imp/layout.csv",
            "--data",
            "imp/data.csv",
            "--self-calibrate",
            "--hold-scale",
            "--no-timing",
            "--params",
            "held_params.csv",
            "-o",
            "held.csv",
        ],
        d,
    );
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("self-calibration of the positions and unit rotations")
            && stdout.contains("scale 1.0000 ± 0.0000"),
        "{stdout}"
    );
    let params = std::fs::read_to_string(d.join("held_params.csv")).unwrap();
    let mut sum = kinematics::Vec3::zeros();
    let mut count = 0;
    for line in params.lines() {
        let f: Vec<&str> = line.split(',').collect();
        if let Some(c) = ["rotation_x", "rotation_y", "rotation_z"]
            .iter()
            .position(|n| f[1] == *n)
        {
            let (v, s): (f64, f64) = (f[2].parse().unwrap(), f[3].parse().unwrap());
            assert!(v.is_finite() && s > 0.0 && s.is_finite(), "{line}");
            sum[c] += v;
            count += 1;
        }
    }
    assert_eq!(count, 24, "{params}");
    assert!(sum.norm() < 1e-12, "the rotations' sum {sum:?}");
    let nominal = unit_positions(&d.join("imp/layout.csv"));
    let held = unit_positions(&d.join("held.csv"));
    let nu = nominal.len() as f64;
    let (mut moved, mut mean) = (0.0f64, kinematics::Vec3::zeros());
    for (r0, r) in nominal.iter().zip(&held) {
        moved = moved.max((r - r0).norm());
        mean += (r - r0) / nu;
    }
    let scale = scale_about(&nominal, &d.join("held.csv")) - 1.0;
    assert!(scale.abs() < 1e-9, "scale moved by {scale}");
    assert!(mean.norm() < 1e-12, "centroid moved by {mean:?}");
    assert!(moved > 1e-5, "the shape did not move ({moved} m)");
    let out = gyrofree(
        &[
            "calibrate-array",
            "--layout",
            "imp/layout.csv",
            "--data",
            "imp/data.csv",
            "--hold-scale",
            "-o",
            "x.csv",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(!d.join("x.csv").exists());
}

/// The least-squares scale of the layout `path` about the nominal `nominal`
/// (`1 + Σ ρ_u·Δr_u / Σ |ρ_u|²`, `ρ_u` the nominal unit positions about their centroid, the
/// shifts about their mean): what `calibrate-array` prints as the self-calibration's scale.
fn scale_about(nominal: &[kinematics::Vec3], path: &Path) -> f64 {
    let fitted = unit_positions(path);
    let nu = nominal.len() as f64;
    let c = nominal.iter().sum::<kinematics::Vec3>() / nu;
    let mean = nominal
        .iter()
        .zip(&fitted)
        .map(|(r0, r)| r - r0)
        .sum::<kinematics::Vec3>()
        / nu;
    let (mut num, mut den) = (0.0, 0.0);
    for (r0, r) in nominal.iter().zip(&fitted) {
        num += (r0 - c).dot(&(r - r0 - mean));
        den += (r0 - c).norm_squared();
    }
    1.0 + num / den
}

/// The self-calibration's process model on the excerpt (no timing, no unit rotations): the
/// default, white snap, puts the free scale within 0.015 of the gyro-referenced dynamic fit's
/// (measured 1.0110 against 1.0043; white jerk gives 1.198, docs/real-data.md), and says so
/// ("snap density"); `--selfcal-process jerk` runs the white-jerk model ("jerk density"); an
/// unknown model is refused with exit code 2.
#[test]
fn the_self_calibration_runs_the_process_model_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let base = [
        "calibrate-array",
        "--layout",
        "imp/layout.csv",
        "--data",
        "imp/data.csv",
        "--no-timing",
        "--no-unit-rotations",
    ];
    let run = |extra: &[&str], out: &str| {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", out]);
        gyrofree(&args, d)
    };
    let snap = run(&["--self-calibrate"], "snap.csv");
    ok(&snap);
    let stdout = String::from_utf8_lossy(&snap.stdout);
    assert!(stdout.contains("snap density"), "{stdout}");
    ok(&run(&["--reference", "imp/reference.csv"], "dyn.csv"));
    let nominal = unit_positions(&d.join("imp/layout.csv"));
    let (s_snap, s_dyn) = (
        scale_about(&nominal, &d.join("snap.csv")),
        scale_about(&nominal, &d.join("dyn.csv")),
    );
    assert!(
        (s_snap - s_dyn).abs() < 0.015,
        "white snap's scale {s_snap} against the gyro-referenced {s_dyn}"
    );
    let jerk = run(
        &["--self-calibrate", "--selfcal-process", "jerk"],
        "jerk.csv",
    );
    ok(&jerk);
    let stdout = String::from_utf8_lossy(&jerk.stdout);
    assert!(stdout.contains("jerk density"), "{stdout}");
    let bad = run(
        &["--self-calibrate", "--selfcal-process", "walk"],
        "bad.csv",
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(!d.join("bad.csv").exists());
}

/// The timing route (a layout with clocks) prints the report of its step 1, the default
/// estimator without the offsets, once and labelled by the stage: with `--initial-rate`
/// 1e10,0,0 the smoother's line saying the rate was contradicted and dropped is the
/// no-timing route's line (`--no-clocks`) behind the label, and every smoother line appears
/// once, with one line saying which noise and jerk the route gave the smoother. Without the
/// option there is no such line. The timing route had printed none of the smoother's lines.
#[test]
fn the_timing_route_prints_its_first_stage_report_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    calibrated(d);
    let run = |extra: &[&str], out: &str| {
        let mut args = vec![
            "reconstruct",
            "--layout",
            "cal.csv",
            "--data",
            "imp/data.csv",
            "-o",
            out,
        ];
        args.extend_from_slice(extra);
        let o = gyrofree(&args, d);
        ok(&o);
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let contradicted = "does not fit the first samples";
    let plain = run(&["--no-clocks", "--initial-rate=1e10,0,0"], "plain.csv");
    let dropped = plain
        .lines()
        .find(|l| l.contains(contradicted))
        .unwrap_or_else(|| panic!("the no-timing route does not say it: {plain}"));
    let (file, line) = dropped.split_once(": smoother: ").unwrap();
    let timed = run(&["--initial-rate=1e10,0,0"], "timed.csv");
    let label = format!("{file}: timing, step 1 (without the offsets): smoother: ");
    let want = format!("{label}{line}");
    assert_eq!(
        timed.lines().filter(|l| l.contains(contradicted)).count(),
        1,
        "{timed}"
    );
    assert!(timed.lines().any(|l| l == want), "{want} not in {timed}");
    let smoother: Vec<&str> = timed.lines().filter(|l| l.contains("smoother: ")).collect();
    assert!(smoother.len() >= 3, "{timed}");
    for l in &smoother {
        assert!(l.starts_with(&label), "unlabelled: {l}");
        assert_eq!(timed.lines().filter(|m| m == l).count(), 1, "twice: {l}");
    }
    assert_eq!(
        timed
            .lines()
            .filter(|l| l.contains("timing, step 1: the estimator was given the noise levels"))
            .count(),
        1,
        "{timed}"
    );
    let without = run(&[], "without.csv");
    assert!(!without.contains(contradicted), "{without}");
    assert!(without.contains(&label), "{without}");
}
