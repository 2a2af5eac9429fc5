//! `gyrofree reconstruct` over many files: a batch writes the same bytes as the files run one
//! by one, a bad file is named without stopping the others (exit 2, summary line), and the
//! threaded pipeline writes what the inline one writes, failing at the first bad line.

mod common;

use std::path::Path;
use std::process::Output;

use common::stderr;

use formats::{DataWriter, write_layout};
use kinematics::Vec3;
use simgen::{Integrator, MotionOptions, MotionProfile, generate_motion};

fn gyrofree(args: &[&str], dir: &Path) -> Output {
    common::bin()
        .args(args)
        .current_dir(dir)
        .env_remove("CI")
        .output()
        .expect("the binary runs")
}

/// A 12-sensor layout `l.csv` and `n` data files `runs/r{i}.csv` of `samples` samples each.
fn setup(dir: &Path, n: usize, samples: usize) {
    let layout = simgen::random_layout(12, 0.3, 3);
    write_layout(
        &mut std::fs::File::create(dir.join("l.csv")).unwrap(),
        &layout,
        false,
        None,
    )
    .unwrap();
    std::fs::create_dir_all(dir.join("runs")).unwrap();
    for i in 0..n {
        let opts = MotionOptions {
            samples,
            dt: 1e-3,
            initial_rate: Vec3::new(1.0, -2.0, 0.5),
            integrator: Integrator::Exact,
            seed: i as u64,
            ..MotionOptions::default()
        };
        let rec = generate_motion(
            &MotionProfile::random_sines(i as u64, 3, 10.0, 20.0, 2.0),
            &opts,
        )
        .unwrap();
        let f = std::fs::File::create(dir.join(format!("runs/r{i}.csv"))).unwrap();
        let mut w = DataWriter::new(std::io::BufWriter::new(f), layout.names()).unwrap();
        for (t, m) in rec.t.iter().zip(&rec.motion) {
            w.write(*t, &layout.outputs(m)).unwrap();
        }
        w.finish().unwrap();
    }
}

const BASE: [&str; 6] = [
    "reconstruct",
    "--layout",
    "l.csv",
    "--solver",
    "ml",
    "--initial-rate=1,-2,0.5",
];

#[test]
fn a_batch_writes_what_single_runs_write() {
    let dir = tempfile::tempdir().unwrap();
    // More rows than one chunk of the pipeline, and a last chunk that is not full.
    setup(dir.path(), 3, 5000);
    let mut args = BASE.to_vec();
    args.extend(["--data", "runs", "--out-dir", "out", "--quiet"]);
    let out = gyrofree(&args, dir.path());
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.lines()
            .any(|l| l.starts_with("gyrofree: reconstruct: 3 files written to out (15000 samples")),
        "{err}"
    );
    for i in 0..3 {
        let a = single_equals_batch(dir.path(), &BASE, i);
        assert!(a.len() > 5000 * 100);
        let data = format!("runs/r{i}.csv");
        // One job at a time runs the threaded pipeline inside the batch: same bytes again.
        let mut serial = BASE.to_vec();
        serial.extend(["--data", &data, "--out-dir", "serial", "--jobs", "1"]);
        let o = gyrofree(&serial, dir.path());
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert!(a == std::fs::read(dir.path().join(format!("serial/r{i}.csv"))).unwrap());
    }
}

/// The default estimator (the smoother) hands out its estimates at the end of the record; the
/// threaded pipeline cuts them into batches that the solver and the writer format, whichever
/// is free. Its bytes are those of the inline pipeline of a batch, which formats them all on
/// one thread.
#[test]
fn the_smoothers_end_written_by_two_threads_is_what_the_inline_pipeline_writes() {
    let dir = tempfile::tempdir().unwrap();
    // Several of the smoother's pieces and of the pipeline's chunks (2048 rows), more than
    // the writer's queue holds, and a last piece that is not full.
    setup(dir.path(), 2, 21_000);
    let base = ["reconstruct", "--layout", "l.csv", "--quiet"];
    let mut args = base.to_vec();
    args.extend(["--data", "runs", "--out-dir", "out", "--jobs", "2"]);
    let out = gyrofree(&args, dir.path());
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    for i in 0..2 {
        let a = single_equals_batch(dir.path(), &base, i);
        assert_eq!(a.iter().filter(|&&c| c == b'\n').count(), 21_001);
    }
}

/// Runs `base` on `runs/r{i}.csv` alone (the threaded pipeline) into `single{i}.csv`, checks
/// that its bytes are those of the batch's `out/r{i}.csv`, and returns them.
fn single_equals_batch(dir: &Path, base: &[&str], i: usize) -> Vec<u8> {
    let mut one = base.to_vec();
    let data = format!("runs/r{i}.csv");
    let single = format!("single{i}.csv");
    one.extend(["--data", &data, "-o", &single]);
    let o = gyrofree(&one, dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let a = std::fs::read(dir.join(&single)).unwrap();
    let b = std::fs::read(dir.join(format!("out/r{i}.csv"))).unwrap();
    assert!(
        a == b,
        "file {i}: threaded single run and inline batch differ"
    );
    a
}

#[test]
fn one_bad_file_is_named_and_the_others_are_written() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path(), 4, 300);
    // r2: a time that goes backwards on line 100.
    let p = dir.path().join("runs/r2.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let first = lines[99].split(',').next().unwrap().to_owned();
    lines[99] = lines[99].replacen(&first, "0", 1);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    let mut args = BASE.to_vec();
    args.extend(["--data", "runs", "--out-dir", "out"]);
    let out = gyrofree(&args, dir.path());
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("runs/r2.csv, line 100, column 't': time 0 does not increase"),
        "{err}"
    );
    let last = err.lines().last().unwrap();
    assert!(
        last.starts_with("gyrofree: reconstruct: 3 of 4 files written to out (900 samples in"),
        "{last}"
    );
    assert!(last.ends_with("1 failed: runs/r2.csv"), "{last}");
    for i in [0, 1, 3] {
        assert!(dir.path().join(format!("out/r{i}.csv")).is_file());
    }
    assert!(
        !dir.path().join("out/r2.csv").exists(),
        "no output for the failed file"
    );
    let leftovers: Vec<_> = std::fs::read_dir(dir.path().join("out"))
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "no temporary file left");
}

#[test]
fn a_bad_line_deep_in_a_file_fails_the_threaded_run_and_keeps_the_old_output() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path(), 1, 9000);
    let p = dir.path().join("runs/r0.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let fields: Vec<&str> = lines[7000].split(',').collect();
    lines[7000] = format!("{},{},oops,{}", fields[0], fields[1], fields[3..].join(","));
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    std::fs::write(dir.path().join("m.csv"), "earlier good output\n").unwrap();
    let mut args = BASE.to_vec();
    args.extend(["--data", "runs/r0.csv", "-o", "m.csv"]);
    let out = gyrofree(&args, dir.path());
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("runs/r0.csv, line 7001, column"), "{err}");
    assert!(err.contains("'oops' is not a number"), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("m.csv")).unwrap(),
        "earlier good output\n"
    );
}

#[test]
fn outputs_must_be_named_once_and_apart_from_the_inputs() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path(), 2, 10);
    let run = |extra: &[&str]| {
        let mut args = BASE.to_vec();
        args.extend(extra);
        gyrofree(&args, dir.path())
    };
    let o = run(&["--data", "runs", "-o", "m.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("for several files or a folder give --out-dir"));
    let o = run(&["--data", "runs/r0.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no output given"));
    let o = run(&["--data", "runs", "--out-dir", "runs"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("refusing to overwrite an input"),
        "{}",
        stderr(&o)
    );
    let o = run(&["--data", "runs/r0.csv", "-o", "runs/r0.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("refusing to overwrite an input"));
}
