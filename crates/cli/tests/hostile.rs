//! Hostile but realistic input (issue 12), class by class, with inputs of our own: every run
//! must end with the documented exit code (docs/cli.md, "The failure contract"), exactly one
//! sentence on stderr on failure, no panic, no hang, no NaN or inf written, no input changed
//! and no earlier good output destroyed by a failed run.
//!
//! Classes owned by other parts of the tree (reconstruction numerics, CSV line bounds) are
//! tested in their own crates and files; this file covers simulate, calibrate, layout preset,
//! the output writer and the exit-code mapping.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{per_line, stderr, write};

/// Longest a hostile run may take before it counts as a hang. The runs here take well under a
/// second; 60 s leaves room for a machine loaded by parallel test binaries.
const HANG: Duration = Duration::from_secs(60);

fn spawn(args: &[&str], dir: &Path) -> Child {
    common::bin()
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs")
}

/// Runs `gyrofree args` in `dir`, failing the test on a hang.
fn run(args: &[&str], dir: &Path) -> Output {
    let mut child = spawn(args, dir);
    let start = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if start.elapsed() > HANG {
            let _ = child.kill();
            panic!("gyrofree {} hung for more than {HANG:?}", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Every regular file under `dir` with a hash of its bytes (FNV-1a 64; a change in any byte
/// changes it with overwhelming probability).
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, (u64, u64)> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let meta = std::fs::symlink_metadata(&p).unwrap();
        if meta.is_file() {
            let bytes = std::fs::read(&p).unwrap();
            let mut h: u64 = 0xcbf2_9ce4_8422_2325;
            for b in &bytes {
                h = (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3);
            }
            out.insert(p, (bytes.len() as u64, h));
        }
    }
    out
}

/// Exit code `code`, one sentence on stderr (after any warnings), no panic or backtrace.
#[track_caller]
fn assert_fails(out: &Output, code: i32, needle: &str) {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(code), "stderr: {err}");
    let lines: Vec<&str> = err
        .trim_end()
        .lines()
        .filter(|l| !l.starts_with("gyrofree: warning:"))
        .collect();
    assert_eq!(lines.len(), 1, "one sentence: {err}");
    assert!(lines[0].starts_with("gyrofree: "), "{err}");
    assert!(err.contains(needle), "'{needle}' not in: {err}");
    for bad in [
        "panicked",
        "RUST_BACKTRACE",
        "stack backtrace",
        "internal error",
    ] {
        assert!(!err.contains(bad), "{err}");
    }
}

/// Success and no NaN or inf in any CSV of `dir`.
#[track_caller]
fn assert_ok_and_finite(out: &Output, dir: &Path) {
    assert!(out.status.success(), "{}", stderr(out));
    for (p, _) in snapshot(dir) {
        if p.extension().is_some_and(|e| e == "csv") {
            let text = std::fs::read_to_string(&p).unwrap();
            for cell in text.split(['\n', ',']) {
                let c = cell.trim().to_ascii_lowercase();
                assert!(
                    !(c.contains("nan") || c.contains("inf")),
                    "{} holds '{cell}'",
                    p.display()
                );
            }
        }
    }
}

/// Nine sensors in a 3-2-2-2-like arrangement, with one odd direction.
const LAYOUT: &str = "name,x,y,z,dx,dy,dz\n\
    o1,0,0,0,1,0,0\no2,0,0,0,0,1,0\no3,0,0,0,0,0,1\n\
    x1,0.1,0,0,0,1,0\nx2,0.1,0,0,0,0,1\ny1,0,0.1,0,1,0,0\n\
    y2,0,0.1,0,0,0,1\nz1,0,0,0.1,1,0,0\nz2,0,0,0.1,0,1,1e-3\n";

/// `simulate` of the layout `L.csv` on the profile `p.toml`, to `m.csv` and `d.csv`.
const SIMULATE_PROFILE: [&str; 9] = [
    "simulate",
    "--layout",
    "L.csv",
    "--profile",
    "p.toml",
    "--motion",
    "m.csv",
    "--data",
    "d.csv",
];

fn simulate_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "simulate", "--layout", "L.csv", "--paper", "--motion", "m.csv", "--data", "d.csv",
    ];
    a.extend_from_slice(extra);
    a
}

// ---------------------------------------------------------------------------------------------
// Class 1 and 6: panics, aborts and unbounded memory on finite input.

#[test]
fn huge_sample_counts_are_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "L.csv", LAYOUT);
    let before = snapshot(dir.path());
    for n in [
        "9223372036854775807",
        "9007199254740993",
        "18446744073709551615",
        "99999999999999999999999999",
    ] {
        let out = run(&simulate_args(&["--samples", n]), dir.path());
        assert_fails(&out, 2, "samples");
        assert_eq!(snapshot(dir.path()), before, "--samples {n}");
    }
    let profile = "samples = 9223372036854775807\n[accel_x]\nkind = \"constant\"\nvalue = 1\n";
    write(dir.path(), "p.toml", profile);
    let before = snapshot(dir.path());
    let out = run(&SIMULATE_PROFILE, dir.path());
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert_eq!(snapshot(dir.path()), before);
}

#[test]
fn extreme_but_finite_options_never_write_inf_or_nan() {
    // Each is finite on its own; combined, the times, the sines, the integrated rate or the
    // outputs overflow. Either a clean refusal (exit 2, one sentence) or finite files.
    let cases: [&[&str]; 9] = [
        &["--dt", "1e307"],
        &["--dt", "1e300", "--samples", "3"],
        &["--dt", "5e-324"],
        &["--noise", "1e308"],
        &["--noise", "1e308", "--noise-kind", "uniform"],
        &["--initial-rate", "1e200,-1e200,1e200"],
        &["--initial-rate", "1e154,1e154,1e154"],
        &["--dt", "1e150", "--integrator", "cubic"],
        &["--samples", "1", "--dt", "1.7976931348623157e308"],
    ];
    for extra in cases {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "L.csv", LAYOUT);
        let out = run(&simulate_args(extra), dir.path());
        if out.status.success() {
            assert_ok_and_finite(&out, dir.path());
        } else {
            assert_fails(&out, 2, "");
            assert!(!dir.path().join("m.csv").exists(), "{extra:?}");
            assert!(!dir.path().join("d.csv").exists(), "{extra:?}");
        }
    }
}

#[test]
fn extreme_profile_values_are_refused_with_the_reason() {
    let profiles = [
        // A sine whose argument overflows.
        "samples = 20\ndt = 1e10\n[ang_accel_x]\nkind = \"sines\"\nterms = [{ amplitude = 1, frequency = 1e300 }]\n",
        // An angular acceleration whose integral overflows.
        "samples = 50\n[ang_accel_y]\nkind = \"constant\"\nvalue = 1e308\n",
        // Steps at the largest finite values.
        "samples = 5\n[accel_z]\nkind = \"steps\"\ninitial = -1.7976931348623157e308\nsteps = [{ t = 1, value = 1.7976931348623157e308 }]\n",
        // The paper's block function with an amplitude that overflows once multiplied.
        "samples = 200\n[accel_x]\nkind = \"paper\"\ncoefficients = [1e308, 1, 0, 1e308, 0.1, 1e308, 0.2, 1e308]\n",
    ];
    for (k, p) in profiles.iter().enumerate() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "L.csv", LAYOUT);
        write(dir.path(), "p.toml", p);
        let out = run(&SIMULATE_PROFILE, dir.path());
        if out.status.success() {
            assert_ok_and_finite(&out, dir.path());
        } else {
            assert_fails(&out, 2, "");
            let err = stderr(&out);
            assert!(
                err.contains("at sample") || err.contains("not finite"),
                "profile {k}: {err}"
            );
        }
    }
}

#[test]
fn extreme_layouts_simulate_or_are_refused_never_panic() {
    let layouts = [
        // Direction of huge magnitude (normalised to (0, 0, -1), not to zero).
        "name,x,y,z,dx,dy,dz\na,0.1,0,0,0,0,-1e200\nb,0,0.1,0,1e-300,0,0\n",
        // Positions at the edge of floating point: outputs overflow on the paper's motion.
        "name,x,y,z,dx,dy,dz\nfar,1e308,1e308,0,0,1,0\n",
        // Subnormal everything.
        "name,x,y,z,dx,dy,dz\nsub,5e-324,0,0,0,5e-324,0\n",
    ];
    for (k, l) in layouts.iter().enumerate() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "L.csv", l);
        let out = run(&simulate_args(&[]), dir.path());
        if out.status.success() {
            assert_ok_and_finite(&out, dir.path());
        } else {
            assert_fails(&out, 2, "");
        }
        if k == 0 {
            // The huge direction is a unit vector, so the data are finite and O(1).
            assert!(out.status.success(), "{}", stderr(&out));
        }
    }
}

#[test]
fn layout_presets_with_extreme_dimensions() {
    for args in [
        &["layout", "preset", "3-2-2-2", "--arm", "1e308"][..],
        &["layout", "preset", "3-2-2-2", "--arm", "5e-324"],
        &[
            "layout",
            "preset",
            "ballistometer",
            "--rb",
            "1e308",
            "--ab",
            "1e308",
        ],
        &[
            "layout",
            "preset",
            "ballistometer",
            "--rb",
            "5e-324",
            "--ab",
            "5e-324",
        ],
        &[
            "layout",
            "preset",
            "3-2-2-2-variant",
            "--rb",
            "1e300",
            "--ab",
            "1e-300",
        ],
    ] {
        let dir = tempfile::tempdir().unwrap();
        let out = run(args, dir.path());
        if out.status.success() {
            let text = String::from_utf8_lossy(&out.stdout).to_ascii_lowercase();
            assert!(
                !text.contains("nan") && !text.contains("inf"),
                "{args:?}: {text}"
            );
        } else {
            assert_fails(&out, 2, "");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Class 2 and 5: hangs and NaN in calibrate.

/// A small calibration set: simulated by the binary itself.
fn calibration_set(dir: &Path) {
    let layout = "name,x,y,z,dx,dy,dz\na,0.1,0.02,-0.03,0,1,0.1\nb,-0.05,0.1,0.04,1,0.2,0\n";
    write(dir, "L.csv", layout);
    let profile = "samples = 200\ndt = 0.01\ninitial_rate = [1.0, -2.0, 0.5]\n\
        [accel_x]\nkind = \"sines\"\nterms = [{ amplitude = 3, frequency = 1.3 }]\n\
        [accel_y]\nkind = \"sines\"\nterms = [{ amplitude = 2, frequency = 0.7, phase = 1 }]\n\
        [ang_accel_x]\nkind = \"sines\"\nterms = [{ amplitude = 20, frequency = 1.1 }]\n\
        [ang_accel_y]\nkind = \"sines\"\nterms = [{ amplitude = 15, frequency = 0.9, phase = 2 }]\n\
        [ang_accel_z]\nkind = \"sines\"\nterms = [{ amplitude = 25, frequency = 1.7, phase = 0.5 }]\n";
    write(dir, "p.toml", profile);
    let out = run(&SIMULATE_PROFILE, dir);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// `file` with the cell at `row` (1-based data line), `col` replaced by `value`.
fn with_cell(dir: &Path, file: &str, row: usize, col: usize, value: &str, to: &str) {
    let text = std::fs::read_to_string(dir.join(file)).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut cells: Vec<String> = lines[row].split(',').map(str::to_owned).collect();
    cells[col] = value.to_owned();
    lines[row] = cells.join(",");
    std::fs::write(dir.join(to), lines.join("\n") + "\n").unwrap();
}

#[test]
fn calibrate_on_extreme_cells_ends_quickly_with_a_reason() {
    let dir = tempfile::tempdir().unwrap();
    calibration_set(dir.path());
    // The motion's columns 1..=9 and the data's 1..=2, each with values from big to absurd.
    let mut cases = Vec::new();
    for value in ["1e160", "-1e300", "1e41", "1e30", "1.7976931348623157e308"] {
        for col in [1, 4, 7, 9] {
            cases.push(("m.csv", col, value));
        }
        cases.push(("d.csv", 1, value));
    }
    for (file, col, value) in cases {
        let hostile = format!("hostile_{file}");
        with_cell(dir.path(), file, 17, col, value, &hostile);
        let (m, d) = if file == "m.csv" {
            (hostile.as_str(), "d.csv")
        } else {
            ("m.csv", hostile.as_str())
        };
        let before = snapshot(dir.path());
        let start = Instant::now();
        let out = run(
            &[
                "calibrate",
                "--layout",
                "L.csv",
                "--data",
                d,
                "--motion",
                m,
                "-o",
                "cal.csv",
            ],
            dir.path(),
        );
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "{file} col {col} = {value}: {:?}",
            start.elapsed()
        );
        let stdout = String::from_utf8_lossy(&out.stdout).to_ascii_lowercase();
        assert!(
            !stdout.contains("nan") && !stdout.contains(" inf"),
            "{file} col {col} = {value}: {stdout}"
        );
        if out.status.success() {
            assert_ok_and_finite(&out, dir.path());
            std::fs::remove_file(dir.path().join("cal.csv")).unwrap();
        } else {
            assert_fails(&out, 2, "sample");
            assert_eq!(snapshot(dir.path()), before, "{file} col {col} = {value}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Class 3: destroyed input, non-atomic output.

#[test]
fn an_output_that_is_an_input_is_refused_in_every_spelling() {
    let dir = tempfile::tempdir().unwrap();
    calibration_set(dir.path());
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    std::fs::hard_link(dir.path().join("L.csv"), dir.path().join("L_hard.csv")).unwrap();
    std::fs::hard_link(dir.path().join("m.csv"), dir.path().join("m_hard.csv")).unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(dir.path().join("d.csv"), dir.path().join("d_link.csv")).unwrap();
    let absolute_layout = dir.path().join("L.csv").display().to_string();
    let cases: Vec<Vec<&str>> = vec![
        // simulate: data or motion onto the layout or the profile, or onto each other.
        vec![
            "simulate", "--layout", "L.csv", "--paper", "--motion", "x.csv", "--data", "L.csv",
        ],
        vec![
            "simulate", "--layout", "L.csv", "--paper", "--motion", "x.csv", "--data", "./L.csv",
        ],
        vec![
            "simulate",
            "--layout",
            "L.csv",
            "--paper",
            "--motion",
            "sub/../L.csv",
            "--data",
            "y.csv",
        ],
        vec![
            "simulate",
            "--layout",
            "L.csv",
            "--paper",
            "--motion",
            "x.csv",
            "--data",
            &absolute_layout,
        ],
        vec![
            "simulate",
            "--layout",
            "L.csv",
            "--paper",
            "--motion",
            "L_hard.csv",
            "--data",
            "y.csv",
        ],
        vec![
            "simulate",
            "--layout",
            "L.csv",
            "--profile",
            "p.toml",
            "--motion",
            "p.toml",
            "--data",
            "y.csv",
        ],
        vec![
            "simulate", "--layout", "L.csv", "--paper", "--motion", "z.csv", "--data", "./z.csv",
        ],
        vec![
            "simulate",
            "--layout",
            "L.csv",
            "--paper",
            "--motion",
            "m.csv",
            "--data",
            "m_hard.csv",
        ],
        // calibrate: -o onto any of its three inputs.
        vec![
            "calibrate",
            "--layout",
            "L.csv",
            "--data",
            "d.csv",
            "--motion",
            "m.csv",
            "-o",
            "m.csv",
        ],
        vec![
            "calibrate",
            "--layout",
            "L.csv",
            "--data",
            "d.csv",
            "--motion",
            "m.csv",
            "-o",
            "./d.csv",
        ],
        vec![
            "calibrate",
            "--layout",
            "L.csv",
            "--data",
            "d.csv",
            "--motion",
            "m.csv",
            "-o",
            "L_hard.csv",
        ],
        vec![
            "calibrate",
            "--layout",
            "L.csv",
            "--data",
            "d.csv",
            "--motion",
            "m.csv",
            "-o",
            "m_hard.csv",
        ],
        #[cfg(unix)]
        vec![
            "calibrate",
            "--layout",
            "L.csv",
            "--data",
            "d.csv",
            "--motion",
            "m.csv",
            "-o",
            "d_link.csv",
        ],
        #[cfg(unix)]
        vec![
            "calibrate",
            "--layout",
            "L.csv",
            "--data",
            "d_link.csv",
            "--motion",
            "m.csv",
            "-o",
            "d.csv",
        ],
    ];
    for args in &cases {
        let before = snapshot(dir.path());
        let out = run(args, dir.path());
        assert_fails(&out, 2, "same file");
        assert_eq!(snapshot(dir.path()), before, "{args:?}");
        assert!(!dir.path().join("x.csv").exists() && !dir.path().join("y.csv").exists());
    }
}

#[test]
fn a_failed_run_leaves_earlier_outputs_untouched() {
    let dir = tempfile::tempdir().unwrap();
    calibration_set(dir.path());
    // Earlier good outputs of simulate (m.csv, d.csv) and calibrate (cal.csv).
    let out = run(
        &[
            "calibrate",
            "--layout",
            "L.csv",
            "--data",
            "d.csv",
            "--motion",
            "m.csv",
            "-o",
            "cal.csv",
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let before = snapshot(dir.path());
    // simulate fails part-way (an output overflows after the first samples were written to the
    // temporary files).
    let out = run(
        &[
            "simulate", "--layout", "L.csv", "--paper", "--dt", "1e307", "--motion", "m.csv",
            "--data", "d.csv",
        ],
        dir.path(),
    );
    assert_fails(&out, 2, "at sample");
    assert_eq!(
        snapshot(dir.path()),
        before,
        "simulate's failure changed a file"
    );
    // calibrate fails on a corrupt motion cell.
    with_cell(dir.path(), "m.csv", 9, 8, "1e200", "bad_m.csv");
    let before = snapshot(dir.path());
    let out = run(
        &[
            "calibrate",
            "--layout",
            "L.csv",
            "--data",
            "d.csv",
            "--motion",
            "bad_m.csv",
            "-o",
            "cal.csv",
        ],
        dir.path(),
    );
    assert_fails(&out, 2, "sample 8");
    assert_eq!(
        snapshot(dir.path()),
        before,
        "calibrate's failure changed a file"
    );
    // Nothing is left behind: no temporary files.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

/// Ctrl-C, `SIGTERM` and `SIGHUP` in the middle of writing: exit code 130, the earlier files at
/// the targets untouched, and no temporary file left (destructors do not run on a signal; an
/// interrupted 10¹²-sample `simulate` had left hidden `.d.csv.*.tmp` files of gigabytes).
#[cfg(unix)]
#[test]
fn an_interrupted_run_removes_its_temporary_files() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "L.csv", LAYOUT);
    let profile = "samples = 1000000000000\n[accel_x]\nkind = \"constant\"\nvalue = 1\n";
    write(dir.path(), "p.toml", profile);
    let temporaries = |d: &Path| -> Vec<String> {
        std::fs::read_dir(d)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect()
    };
    for signal in ["INT", "TERM", "HUP"] {
        write(dir.path(), "d.csv", "old data\n");
        write(dir.path(), "m.csv", "old motion\n");
        let mut child = spawn(&SIMULATE_PROFILE, dir.path());
        // Wait until both temporary files exist (the run is writing), then interrupt it.
        let start = Instant::now();
        while temporaries(dir.path()).len() < 2 {
            assert!(start.elapsed() < HANG, "no temporary files appeared");
            assert!(child.try_wait().unwrap().is_none(), "the run ended early");
            std::thread::sleep(Duration::from_millis(20));
        }
        let killed = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(killed.success());
        let start = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(start.elapsed() < HANG, "SIG{signal} did not end the run");
            std::thread::sleep(Duration::from_millis(20));
        };
        let out = child.wait_with_output().unwrap();
        assert_eq!(status.code(), Some(130), "SIG{signal}: {}", stderr(&out));
        assert!(stderr(&out).contains("interrupted"), "{}", stderr(&out));
        assert_eq!(temporaries(dir.path()), Vec::<String>::new(), "SIG{signal}");
        let read = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap();
        assert_eq!(read("d.csv"), "old data\n");
        assert_eq!(read("m.csv"), "old motion\n");
    }
}

#[test]
fn demo_and_paper_replace_their_files_only_when_done() {
    let dir = tempfile::tempdir().unwrap();
    // An output "file" that is a directory makes the demo fail part-way; the files it had
    // written before stay whole (each is committed on its own), none is a temporary.
    std::fs::create_dir_all(dir.path().join("out/omega.svg")).unwrap();
    let out = run(&["demo", "--out", "out"], dir.path());
    assert_fails(&out, 2, "omega.svg");
    let csv = std::fs::read_to_string(dir.path().join("out/motion.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3001, "the motion file is whole");
    for e in std::fs::read_dir(dir.path().join("out")).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!n.ends_with(".tmp"), "{n}");
    }
}

// ---------------------------------------------------------------------------------------------
// Class 7: exit codes of I/O failures and missing folders.

#[test]
fn io_failures_exit_1_missing_folders_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "L.csv", LAYOUT);
    let out = run(
        &[
            "simulate",
            "--layout",
            "L.csv",
            "--paper",
            "--motion",
            "m.csv",
            "--data",
            "no/such/dir/d.csv",
        ],
        dir.path(),
    );
    assert_fails(&out, 2, "cannot create");
    assert!(!dir.path().join("m.csv").exists(), "nothing committed");
    if Path::new("/dev/full").exists() {
        let out = run(
            &[
                "simulate",
                "--layout",
                "L.csv",
                "--paper",
                "--motion",
                "m.csv",
                "--data",
                "/dev/full",
            ],
            dir.path(),
        );
        assert_fails(&out, 1, "cannot write");
        assert!(
            !dir.path().join("m.csv").exists(),
            "the motion is not committed alone"
        );
    }
    // /dev/null is a valid sink and stays a device.
    let out = run(
        &[
            "simulate",
            "--layout",
            "L.csv",
            "--paper",
            "--motion",
            "/dev/null",
            "--data",
            "d.csv",
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        assert!(
            std::fs::metadata("/dev/null")
                .unwrap()
                .file_type()
                .is_char_device()
        );
    }
}

#[test]
fn bad_flags_are_one_sentence_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "L.csv", LAYOUT);
    for extra in [
        &["--samples", "0"][..],
        &["--samples", "-1"],
        &["--dt", "0"],
        &["--dt", "nan"],
        &["--dt", "-inf"],
        &["--noise", "-1e-300"],
        &["--initial-rate", "1,2"],
        &["--initial-rate", "1,2,inf"],
        &["--seed", "-1"],
    ] {
        let out = run(&simulate_args(extra), dir.path());
        assert_fails(&out, 2, "");
    }
}

// ---------------------------------------------------------------------------------------------
// A user's own exporter: the files a logger or spreadsheet writes (other separators, a decimal
// comma, units in the names, blank and comment lines, quotes). Each is either read exactly as
// the clean file or refused with one sentence naming the file and line; none is misread.

/// The clean set of the exporter tests: `L.csv`, a 1 kHz record `d.csv` (with `m.csv`), and
/// earlier outputs `r.csv` and `f.csv` of a run on the clean file.
fn exporter_set(dir: &Path) -> (String, String) {
    write(dir, "L.csv", LAYOUT);
    let profile = "samples = 200\ndt = 0.001\ninitial_rate = [0.5, -1.0, 2.0]\n\
        [accel_x]\nkind = \"sines\"\nterms = [{ amplitude = 20.0, frequency = 15.0 }]\n\
        [ang_accel_z]\nkind = \"sines\"\nterms = [{ amplitude = 300.0, frequency = 20.0 }]\n";
    write(dir, "p.toml", profile);
    let out = run(&SIMULATE_PROFILE, dir);
    assert!(out.status.success(), "{}", stderr(&out));
    let rec = run(&reconstruct_args("d.csv", "r.csv"), dir);
    assert!(rec.status.success(), "{}", stderr(&rec));
    let fil = run(&filter_args("d.csv", "f.csv"), dir);
    assert!(fil.status.success(), "{}", stderr(&fil));
    let read = |n: &str| std::fs::read_to_string(dir.join(n)).unwrap();
    (read("r.csv"), read("f.csv"))
}

fn reconstruct_args<'a>(data: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "reconstruct",
        "--layout",
        "L.csv",
        "--data",
        data,
        "--initial-rate=0.5,-1,2",
        "-o",
        out,
    ]
}

fn filter_args<'a>(input: &'a str, out: &'a str) -> Vec<&'a str> {
    vec!["filter", "--cfc", "60", "--in", input, "--out", out]
}

/// The filtered rows without the comment line that names the input.
fn filtered_rows(text: &str) -> String {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn exporter_variants_that_cannot_be_read_exactly_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    exporter_set(dir.path());
    let clean = std::fs::read_to_string(dir.path().join("d.csv")).unwrap();
    let quoted_comma = per_line(&clean, |i, l| {
        if i == 0 {
            l.to_owned()
        } else {
            l.split(',')
                .map(|c| format!("\"{}\"", c.replace('.', ",")))
                .collect::<Vec<_>>()
                .join(",")
        }
    });
    let variants: Vec<(&str, String, &str)> = vec![
        (
            "semicolon.csv",
            clean.replace(',', ";"),
            "line 1: the header 't;o1;o2;o3;x1;x2;y1;y2;z1;z2' is one column whose names are \
             separated by ';'",
        ),
        (
            "semicolon_comma.csv",
            clean.replace(',', ";").replace('.', ","),
            "separated by ';': gyrofree reads comma-separated files with '.' as the decimal point",
        ),
        ("tab.csv", clean.replace(',', "\t"), "separated by tabs"),
        (
            "quoted_comma.csv",
            quoted_comma,
            "line 2, column 'x1': '-0,05' is not a number: gyrofree reads '.' as the decimal \
             point and no thousands separator",
        ),
        (
            "trailing.csv",
            per_line(&clean, |_, l| format!("{l},")),
            "line 1: header column 11 has no name (a separator at the end of the line?)",
        ),
        (
            "trailing_rows.csv",
            per_line(&clean, |i, l| {
                if i == 0 {
                    l.to_owned()
                } else {
                    format!("{l},")
                }
            }),
            "line 2: 11 fields where the header has 10 (a separator at the end of the line?)",
        ),
        (
            "units.csv",
            per_line(&clean, |i, l| {
                if i == 0 {
                    l.replacen('t', "t (s)", 1)
                } else {
                    l.to_owned()
                }
            }),
            "column 't (s)' looks like it: name the column exactly 't', with the times in seconds",
        ),
        (
            "upper.csv",
            per_line(&clean, |i, l| {
                if i == 0 {
                    l.to_uppercase()
                } else {
                    l.to_owned()
                }
            }),
            "column 'T' looks like it",
        ),
    ];
    for (name, text, _) in &variants {
        write(dir.path(), name, text);
    }
    let before = snapshot(dir.path());
    for (name, _, needle) in &variants {
        let rec = run(&reconstruct_args(name, "r.csv"), dir.path());
        assert_fails(&rec, 2, &format!("gyrofree: {name}"));
        assert_fails(&rec, 2, needle);
        assert_eq!(snapshot(dir.path()), before, "reconstruct {name}");
        let fil = run(&filter_args(name, "f.csv"), dir.path());
        assert_fails(&fil, 2, name);
        assert_eq!(snapshot(dir.path()), before, "filter {name}");
    }
    // The filter's own sentences (it reads with the `csv` crate).
    let fil = |name: &str| stderr(&run(&filter_args(name, "f.csv"), dir.path()));
    assert!(
        fil("semicolon_comma.csv").contains("line 1: the header"),
        "{}",
        fil("semicolon_comma.csv")
    );
    assert!(fil("tab.csv").contains("separated by tabs"));
    assert!(fil("quoted_comma.csv").contains("gyrofree reads '.' as the decimal point"));
    assert!(fil("trailing_rows.csv").contains("(a separator at the end of the line?)"));
    assert!(fil("units.csv").contains("column 't (s)' looks like it"));
}

#[test]
fn exporter_variants_that_are_unambiguous_read_as_the_clean_file() {
    let dir = tempfile::tempdir().unwrap();
    let (clean_rec, clean_fil) = exporter_set(dir.path());
    let clean = std::fs::read_to_string(dir.path().join("d.csv")).unwrap();
    let lines: Vec<&str> = clean.lines().collect();
    let mid = lines.len() / 2;
    let with_lines = |extra: &[&str]| {
        let mut v: Vec<&str> = lines[..mid].to_vec();
        v.extend_from_slice(extra);
        v.extend_from_slice(&lines[mid..]);
        v.join("\n") + "\n\n\n"
    };
    let reversed = per_line(&clean, |_, l| {
        let cells: Vec<&str> = l.split(',').collect();
        let mut out = vec![cells[0]];
        out.extend(cells[1..].iter().rev());
        out.join(",")
    });
    let variants = [
        ("blank.csv", with_lines(&[""])),
        ("white.csv", with_lines(&["   ", "\t"])),
        (
            "comment.csv",
            format!("# logger v2\n{}", with_lines(&["# pause"])),
        ),
        (
            "quoted.csv",
            per_line(&clean, |_, l| {
                l.split(',')
                    .map(|c| format!("\"{c}\""))
                    .collect::<Vec<_>>()
                    .join(",")
            }),
        ),
        (
            "spaces.csv",
            per_line(&clean, |_, l| l.replace(',', " , ") + "  "),
        ),
        ("crlf.csv", clean.replace('\n', "\r\n")),
        ("reversed.csv", reversed),
    ];
    for (name, text) in &variants {
        write(dir.path(), name, text);
        let rec = run(&reconstruct_args(name, "r2.csv"), dir.path());
        assert!(rec.status.success(), "reconstruct {name}: {}", stderr(&rec));
        let got = std::fs::read_to_string(dir.path().join("r2.csv")).unwrap();
        assert_eq!(got, clean_rec, "reconstruct {name}");
        let fil = run(&filter_args(name, "f2.csv"), dir.path());
        assert!(fil.status.success(), "filter {name}: {}", stderr(&fil));
        if *name != "reversed.csv" {
            let got = std::fs::read_to_string(dir.path().join("f2.csv")).unwrap();
            assert_eq!(
                filtered_rows(&got),
                filtered_rows(&clean_fil),
                "filter {name}"
            );
        }
    }
}

#[test]
fn times_that_look_like_milliseconds_are_questioned() {
    let dir = tempfile::tempdir().unwrap();
    exporter_set(dir.path());
    let clean = std::fs::read_to_string(dir.path().join("d.csv")).unwrap();
    // The sample index as the time: what a logger writing milliseconds at 1 kHz gives.
    let ms = per_line(&clean, |i, l| {
        if i == 0 {
            l.to_owned()
        } else {
            let (_, rest) = l.split_once(',').unwrap();
            format!("{},{rest}", i - 1)
        }
    });
    write(dir.path(), "ms.csv", &ms);
    let out = run(&reconstruct_args("ms.csv", "r2.csv"), dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(
            "gyrofree: warning: ms.csv: the first two samples are 1 s apart: t is read in \
             seconds (if the logger wrote milliseconds, divide t by 1000)"
        ),
        "{}",
        stderr(&out)
    );
    // The clean 1 kHz file is not questioned.
    let out = run(&reconstruct_args("d.csv", "r2.csv"), dir.path());
    assert!(!stderr(&out).contains("apart"), "{}", stderr(&out));
    // A motion in milliseconds: `impact` filters it only at a rate its CFC allows, so
    // unfiltered is where the milliseconds would pass unnoticed.
    let motion = std::fs::read_to_string(dir.path().join("m.csv")).unwrap();
    let ms = per_line(&motion, |i, l| {
        if i == 0 {
            l.to_owned()
        } else {
            let (_, rest) = l.split_once(',').unwrap();
            format!("{},{rest}", i - 1)
        }
    });
    write(dir.path(), "ms_m.csv", &ms);
    let args = [
        "impact",
        "--motion",
        "ms_m.csv",
        "--unfiltered",
        "--json",
        "x.json",
    ];
    let out = run(&args, dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("warning: ms_m.csv: the first two samples are 1 s apart"),
        "{}",
        stderr(&out)
    );
    let args = [
        "impact",
        "--motion",
        "m.csv",
        "--unfiltered",
        "--json",
        "x.json",
    ];
    assert!(!stderr(&run(&args, dir.path())).contains("apart"));
}

#[test]
fn positions_that_look_like_millimetres_are_questioned() {
    let dir = tempfile::tempdir().unwrap();
    exporter_set(dir.path());
    // The layout with its positions written in millimetres.
    let mm = per_line(LAYOUT, |i, l| {
        if i == 0 {
            return l.to_owned();
        }
        let c: Vec<&str> = l.split(',').collect();
        let pos = c[1..4]
            .iter()
            .map(|x| (x.parse::<f64>().unwrap() * 1000.0).to_string());
        let mut out = vec![c[0].to_owned()];
        out.extend(pos);
        out.extend(c[4..].iter().map(|x| x.to_string()));
        out.join(",")
    });
    write(dir.path(), "mm.csv", &mm);
    let warning = "gyrofree: warning: mm.csv: sensor 'x1' has a coordinate of 100 m: positions are \
                   read in metres (if they are millimetres, divide x, y and z by 1000)";
    for args in [
        vec!["layout", "info", "mm.csv"],
        vec![
            "reconstruct",
            "--layout",
            "mm.csv",
            "--data",
            "d.csv",
            "-o",
            "r2.csv",
        ],
    ] {
        let out = run(&args, dir.path());
        assert!(stderr(&out).contains(warning), "{args:?}: {}", stderr(&out));
        let out = run(
            &args
                .iter()
                .map(|a| a.replace("mm.csv", "L.csv"))
                .collect::<Vec<_>>()
                .iter()
                .map(String::as_str)
                .collect::<Vec<_>>(),
            dir.path(),
        );
        assert!(
            !stderr(&out).contains("positions are read in metres"),
            "{}",
            stderr(&out)
        );
    }
}

/// Values no accelerometer record holds (the driver's rules 3 and 4): a reading of 1e308,
/// every reading times 1e300, time steps of 1e-303 s or 1e290 s. `reconstruct` had written
/// σ_L of 3e307, an infinite `nis` or infinite 1-σ columns for them with exit 0; now each is
/// refused with the line and the reason, exit 2, and no output is written, on every solver
/// the layout has.
#[test]
fn readings_and_time_steps_beyond_any_instrument_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    exporter_set(d);
    let clean = std::fs::read_to_string(d.join("d.csv")).unwrap();
    let edit = |f: &dyn Fn(usize, &str) -> String| {
        per_line(&clean, |i, l| if i == 0 { l.to_owned() } else { f(i, l) })
    };
    let one_huge = edit(&|i, l| {
        if i == 7 {
            let (t, rest) = l.split_once(',').unwrap();
            let (_, rest) = rest.split_once(',').unwrap();
            format!("{t},1e308,{rest}")
        } else {
            l.to_owned()
        }
    });
    let all_huge = edit(&|_, l| {
        let mut c: Vec<String> = l.split(',').map(str::to_owned).collect();
        for v in &mut c[1..] {
            *v = format!("{:e}", v.parse::<f64>().unwrap() * 1e300);
        }
        c.join(",")
    });
    let scaled_time = |factor: f64| {
        edit(&|_, l| {
            let (t, rest) = l.split_once(',').unwrap();
            format!("{:e},{rest}", t.parse::<f64>().unwrap() * factor)
        })
    };
    let cases = [
        ("one.csv", one_huge, "line 8: output 1 of the sample"),
        ("all.csv", all_huge, "line 2: output 4 of the sample"),
        ("tiny.csv", scaled_time(1e-300), "line 3: the step of"),
        ("big.csv", scaled_time(1e293), "line 3: the step of"),
    ];
    for (name, text, said) in cases {
        write(d, name, &text);
        for solver in ["smoother", "filter", "ml", "auto", "pencil"] {
            let mut args = reconstruct_args(name, "out.csv");
            args.extend(["--solver", solver]);
            let out = run(&args, d);
            assert_fails(&out, 2, said);
            assert!(!d.join("out.csv").exists(), "{name} {solver}");
        }
    }
}
