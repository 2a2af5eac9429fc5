//! `gyrofree reconstruct` on a calibrated array layout that carries its units' sampling clocks:
//! the timing-aware route of `arrays::estimator`, on the in-repo excerpt of the MIMU4444BT
//! recording.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use arrays::estimator::{RecordOptions, Timing, reconstruct_record};
use arrays::layout::read_array_layout;
use formats::{DataMatch, read_data};

fn gyrofree(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gyrofree"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("gyrofree runs")
}

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../arrays/tests/data/exp_1_excerpt.bin")
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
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
    let fx = fixture();
    ok(&gyrofree(
        &["import", "mimu4444bt", fx.to_str().unwrap(), "--out", "imp"],
        d,
    ));
    ok(&gyrofree(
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
        d,
    ));
    let cal = read_array_layout(d.join("cal.csv")).unwrap();
    assert!(cal.has_clocks(), "calibrate-array writes a clock per unit");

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

    std::fs::write(d.join("partial.csv"), "t,imu1,imu2\n0,0,0\n").unwrap();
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
    assert!(String::from_utf8_lossy(&out.stderr).contains("no column 'imu3'"));
    assert!(!d.join("never.csv").exists());
}
