//! `gyrofree demo` end to end: it runs with no input, writes its files, and calibration makes
//! the reconstruction better (the point of the demo).

mod common;

#[test]
fn demo_runs_and_calibration_pays_off() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("demo");
    let out = common::bin()
        .args(["demo", "--out"])
        .arg(&out_dir)
        .output()
        .expect("the binary runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "layout_nominal.csv",
        "layout_real.csv",
        "layout_calibrated.csv",
        "calib_motion.csv",
        "calib_data.csv",
        "motion.csv",
        "data.csv",
        "reconstructed_nominal.csv",
        "reconstructed_calibrated.csv",
        "omega.svg",
        "omega_error.svg",
    ] {
        let p = out_dir.join(f);
        assert!(
            std::fs::metadata(&p).map(|m| m.len() > 0).unwrap_or(false),
            "{f} missing"
        );
    }
    // The report's RMS Ω error (first number of each row) with the calibrated layout must be
    // well below the one with the nominal layout: mounting errors of 1 mm / 1° dominate the
    // 0.01 m/s² noise, and calibration removes them to ~0.01 mm / 0.003°.
    let rms = |label: &str| -> f64 {
        let line = stdout
            .lines()
            .find(|l| l.trim_start().starts_with(label))
            .unwrap_or_else(|| panic!("no '{label}' row in:\n{stdout}"));
        line.split_whitespace().nth(1).unwrap().parse().unwrap()
    };
    let (nominal, calibrated) = (rms("nominal "), rms("calibrated "));
    assert!(
        calibrated.is_finite() && calibrated < 0.2 * nominal,
        "{calibrated} vs {nominal}"
    );
    // The calibrated layout reads back as a layout with bias and scale columns.
    let table = formats::read_layout(out_dir.join("layout_calibrated.csv")).unwrap();
    assert_eq!(table.layout.len(), 12);
    assert!(table.layout.has_instrument_errors());
}
