//! Faults of the array commands put on the right file and the right exit code: hostile layouts
//! refused as the layout's fault by `evaluate`, `calibrate-array` and `reconstruct`; an input
//! problem met at the end of the timing-aware reconstruction is an input error (exit 2), not a
//! numerical failure; `reconstruct` reads a clock layout once (it can come from a pipe).

mod common;

use std::io::Write as _;
use std::path::Path;
use std::process::{Output, Stdio};

use common::{bin, gyrofree, imported, ok, stderr};

/// `text` (a layout CSV) with cell `col` (0-based) of every data line in `rows` (1-based)
/// replaced by `value`.
fn with_cells(text: &str, rows: &[usize], col: usize, value: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if !rows.contains(&i) {
                return format!("{l}\n");
            }
            let mut cells: Vec<&str> = l.split(',').collect();
            cells[col] = value;
            cells.join(",") + "\n"
        })
        .collect()
}

/// `text` (a layout CSV without instrument columns) with the columns bias and scale: 0 and 1,
/// but `b` and `k` on the first sensor.
fn with_instrument(text: &str, b: &str, k: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| match i {
            0 => format!("{l},bias,scale\n"),
            1 => format!("{l},{b},{k}\n"),
            _ => format!("{l},0,1\n"),
        })
        .collect()
}

/// The error line of a failed run (the last line of stderr; warnings about the layout's
/// positions in millimetres may come before it), after checking exit code 2 and that no
/// output was written.
#[track_caller]
fn refused(out: &Output, dir: &Path, outputs: &[&str]) -> String {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for o in outputs {
        assert!(!dir.join(o).exists(), "{o} written: {err}");
    }
    let lines: Vec<&str> = err.lines().collect();
    let last = lines.last().copied().unwrap_or_default().to_owned();
    for l in &lines[..lines.len().saturating_sub(1)] {
        assert!(
            l.starts_with("gyrofree: warning: ")
                || l.contains(": timing-aware reconstruction with"),
            "not one sentence: {err}"
        );
    }
    last
}

/// `evaluate`, `calibrate-array` and `reconstruct` on the imported excerpt, each writing one
/// output (`e.json`, `cal.csv`, `m.csv`); the tests add `--layout`.
const ARRAY_COMMANDS: [&[&str]; 3] = [
    &[
        "evaluate",
        "--data",
        "imp/data.csv",
        "--reference",
        "imp/reference.csv",
        "--json",
        "e.json",
    ],
    &[
        "calibrate-array",
        "--data",
        "imp/data.csv",
        "--reference",
        "imp/reference.csv",
        "-o",
        "cal.csv",
    ],
    &["reconstruct", "--data", "imp/data.csv", "-o", "m.csv"],
];

/// A layout whose geometry overflows (a coordinate of 1e308 m: the quadratic form of the
/// sensor is infinite) is refused when read, naming the layout, by the three commands (it had
/// been "data.csv: an entry of the 12-column system [H G] is not finite" in `evaluate`, and
/// `calibrate-array`'s dynamic fit had not stopped); the layouts whose rows are finite but
/// which cannot serve (1e154 m and 1e20 m among millimetres, denormal positions, a noise level
/// of 1e-300) are refused naming the layout too (`calibrate-array` had named
/// the data file: "a sample's H is rank-deficient in the dynamic fit"). A direction of norm
/// 1e-300 is a direction: the commands run.
#[test]
fn hostile_layouts_are_refused_naming_the_layout() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let clean = std::fs::read_to_string(d.join("imp/layout.csv")).unwrap();
    let header: Vec<&str> = clean.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let all: Vec<usize> = (1..clean.lines().count()).collect();
    let cases = [
        (
            "x 1e308",
            with_cells(&clean, &[1], col("x"), "1e308"),
            "sensor 'imu1_x' at (1e308",
        ),
        (
            "x and y 1e308",
            with_cells(
                &with_cells(&clean, &[1], col("x"), "1e308"),
                &[1],
                col("y"),
                "-1e308",
            ),
            "overflows (not finite)",
        ),
        (
            "x 1e154",
            with_cells(&clean, &[1], col("x"), "1e154"),
            "has rank 1 < 9",
        ),
        (
            "x 1e20",
            with_cells(&clean, &[1], col("x"), "1e20"),
            "has rank 1 < 9",
        ),
        (
            "all at 1e154",
            with_cells(&clean, &all, col("y"), "1e154"),
            "has rank",
        ),
        (
            "denormal positions",
            with_cells(
                &with_cells(
                    &with_cells(&clean, &all, col("x"), "5e-324"),
                    &all,
                    col("y"),
                    "4e-323",
                ),
                &all,
                col("z"),
                "1e-320",
            ),
            "has rank 3 < 9",
        ),
        (
            "a noise level of 1e-300",
            with_cells(&clean, &[1], col("noise"), "1e-300"),
            "the layout's H = [s c] has rank 1 < 6",
        ),
    ];
    let commands = ARRAY_COMMANDS;
    for (what, text, expect) in &cases {
        std::fs::write(d.join("h.csv"), text).unwrap();
        for cmd in commands {
            // `reconstruct` is refused by its own estimator, the smoother (which serves fewer
            // independent sensors than the per-sample solver), in its words.
            let overflow = expect.contains("1e308") || expect.contains("overflows");
            let expect = if cmd[0] == "reconstruct" && !overflow {
                "cannot be served by solver 'smoother'"
            } else {
                expect
            };
            let mut args = cmd.to_vec();
            args.extend(["--layout", "h.csv"]);
            let out = gyrofree(&args, d);
            let line = refused(&out, d, &["e.json", "cal.csv", "m.csv"]);
            assert!(
                line.starts_with("gyrofree: h.csv"),
                "{what}, {}: {line}",
                cmd[0]
            );
            assert!(line.contains(expect), "{what}, {}: {line}", cmd[0]);
            assert!(!line.contains("imp/data.csv"), "{what}, {}: {line}", cmd[0]);
        }
    }
    // A direction of norm 1e-300 is normalised: read and served.
    let tiny = with_cells(
        &with_cells(&clean, &[1], col("dx"), "1e-300"),
        &[1],
        col("dy"),
        "1e-300",
    );
    std::fs::write(d.join("h.csv"), tiny).unwrap();
    let mut args = commands[0].to_vec();
    args.extend(["--layout", "h.csv"]);
    ok(&gyrofree(&args, d));
}

/// A layout whose instrument errors are out of range (a bias of 1e308 or 1e18 m/s², a scale
/// factor of 5e-324 or 1e308, a bias of 1e5 with a scale of 1e-5: 1e10 m/s² referred to the
/// input) is refused by the three commands, naming the layout, the sensor and the column. The
/// bias had made `evaluate` say "imp/data.csv: the start of the refinement is not finite" and
/// `reconstruct` "imp/data.csv: the smoother solver did not converge at t = 0"; the tiny scale
/// the same; `calibrate-array` had run (it fits the biases and scales afresh).
#[test]
fn instrument_errors_out_of_range_are_the_layouts_fault() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let clean = std::fs::read_to_string(d.join("imp/layout.csv")).unwrap();
    let with_instrument = |b: &str, k: &str| with_instrument(&clean, b, k);
    let commands = ARRAY_COMMANDS;
    for (b, k, column) in [
        ("1e308", "1", "bias"),
        ("1e18", "1", "bias"),
        ("1e5", "1e-5", "bias"),
        ("0", "5e-324", "scale"),
        ("0", "1e308", "scale"),
    ] {
        std::fs::write(d.join("h.csv"), with_instrument(b, k)).unwrap();
        for cmd in commands {
            let mut args = cmd.to_vec();
            args.extend(["--layout", "h.csv"]);
            let line = refused(&gyrofree(&args, d), d, &["e.json", "cal.csv", "m.csv"]);
            let expect = format!("gyrofree: h.csv: sensor 'imu1_x', column '{column}': ");
            assert!(line.starts_with(&expect), "{b}, {k}, {}: {line}", cmd[0]);
        }
    }
    // A bias of 0.3 m/s² and a scale of 1.02: read and served.
    std::fs::write(d.join("h.csv"), with_instrument("0.3", "1.02")).unwrap();
    let mut args = commands[0].to_vec();
    args.extend(["--layout", "h.csv"]);
    ok(&gyrofree(&args, d));
}

/// A data cell or a reference rate far beyond any sensor's range (an accelerometer reading of
/// 1e40 or 1e308 m/s², or 1e10 m/s² through a scale of 1e-6; a rate of 1e40 rad/s) is refused
/// by `evaluate` and `calibrate-array`, naming the file, the column and the time, with nothing
/// written. They had stopped with "data.csv: the start of the refinement is not finite",
/// "data.csv: sensor 'imu1_x': direction is not finite", or, for the reference, an error
/// naming the layout (its condition number) or the data file.
#[test]
fn readings_and_rates_beyond_any_sensors_range_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let data = std::fs::read_to_string(d.join("imp/data.csv")).unwrap();
    let reference = std::fs::read_to_string(d.join("imp/reference.csv")).unwrap();
    let t_of_line_100 = data.lines().nth(99).unwrap().split(',').next().unwrap();
    // The layout with a scale of 1e-6 on imu1_x (its data unit 1e6 m/s²: the excerpt's
    // readings, at most 114, are 1.14e8 m/s² or less).
    let layout = std::fs::read_to_string(d.join("imp/layout.csv")).unwrap();
    std::fs::write(d.join("tiny.csv"), with_instrument(&layout, "0", "1e-6")).unwrap();
    let commands = [ARRAY_COMMANDS[0], ARRAY_COMMANDS[1]];
    for (layout, cell, file, expect) in [
        (
            "imp/layout.csv",
            "1e40",
            "d.csv",
            "sensor 'imu1_x' at t = {t} s reads 1e40, beyond",
        ),
        (
            "imp/layout.csv",
            "-1e308",
            "d.csv",
            "sensor 'imu1_x' at t = {t} s reads -1e308,",
        ),
        (
            "tiny.csv",
            "1e4",
            "d.csv",
            "sensor 'imu1_x' at t = {t} s reads 10000 (10000000000 m/s² calibrated by the bias \
             and scale of tiny.csv), beyond ±1e9 m/s²",
        ),
        (
            "imp/layout.csv",
            "1e40",
            "r.csv",
            "the rate ang_rate_x = 1e40 rad/s at t = {t} s",
        ),
    ] {
        let (d_text, r_text) = if file == "d.csv" {
            (with_cells(&data, &[99], 1, cell), reference.clone())
        } else {
            (data.clone(), with_cells(&reference, &[99], 1, cell))
        };
        std::fs::write(d.join("d.csv"), d_text).unwrap();
        std::fs::write(d.join("r.csv"), r_text).unwrap();
        for cmd in commands {
            let args: Vec<&str> = cmd
                .iter()
                .map(|a| match *a {
                    "imp/data.csv" => "d.csv",
                    "imp/reference.csv" => "r.csv",
                    other => other,
                })
                .chain(["--layout", layout])
                .collect();
            let line = refused(&gyrofree(&args, d), d, &["e.json", "cal.csv"]);
            let expect = format!("gyrofree: {file}: {}", expect.replace("{t}", t_of_line_100));
            assert!(line.starts_with(&expect), "{}, {cell}: {line}", cmd[0]);
        }
    }
    // `reconstruct` with the clocks of a calibrated layout: its per-sample model refuses the
    // reading too (it had said "d.csv: the start of the refinement is not finite"); without
    // the clocks the driver's range rule refuses it (before, the smoother's innovation gate
    // dropped the sample and the run succeeded: the two routes now agree).
    calibrated(d);
    std::fs::write(d.join("d.csv"), with_cells(&data, &[99], 1, "1e40")).unwrap();
    let run = [
        "reconstruct",
        "--layout",
        "cal.csv",
        "--data",
        "d.csv",
        "-o",
        "m.csv",
    ];
    let line = refused(&gyrofree(&run, d), d, &["m.csv"]);
    let expect = format!("gyrofree: d.csv: sensor 'imu1_x' at t = {t_of_line_100} s reads 1e40");
    assert!(line.starts_with(&expect), "{line}");
    let mut args = run.to_vec();
    args.push("--no-clocks");
    let line = refused(&gyrofree(&args, d), d, &["m.csv"]);
    let expect = format!(
        "gyrofree: d.csv line 100: output 1 of the sample at t = {t_of_line_100} is 1e40: with \
         the layout's bias and scale that is an acceleration beyond ±1e9 m/s²"
    );
    assert!(line.starts_with(&expect), "{line}");
}

/// A calibrated layout with a clock per unit (`calibrate-array` on the excerpt) in `cal.csv`.
fn calibrated(d: &Path) {
    common::calibrated(d);
    let text = std::fs::read_to_string(d.join("cal.csv")).unwrap();
    assert!(
        text.lines().next().unwrap().contains("clock_beat"),
        "{text}"
    );
}

/// `reconstruct` with the clocks of a calibrated layout and a jerk density of 0: the
/// estimator refuses the option when the record is solved, at the end of the timing-aware
/// reconstruction (`TimingEstimator::finish`). That is the input's fault, exit 2, as without
/// the clocks; it had been turned into a numerical failure (exit 1).
#[test]
fn an_input_problem_at_the_end_of_the_timing_route_is_an_input_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    calibrated(d);
    for clocks in [true, false] {
        let mut args = vec![
            "reconstruct",
            "--layout",
            "cal.csv",
            "--data",
            "imp/data.csv",
            "--jerk",
            "0",
            "-o",
            "m.csv",
        ];
        if !clocks {
            args.push("--no-clocks");
        }
        let out = gyrofree(&args, d);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "clocks {clocks}: {err}");
        assert!(!d.join("m.csv").exists(), "{err}");
        let last = err.lines().last().unwrap_or_default();
        assert!(
            last.contains("the jerk spectral density = 0 is not accepted"),
            "clocks {clocks}: {err}"
        );
    }
}

/// An initial rate whose square overflows (1e308 rad/s, or 1e154 in each component) is
/// refused by `reconstruct` on both routes (the layout's clocks, `--no-clocks`) and by
/// `evaluate`, exit 2, before anything is read or written. Both routes had dropped it without
/// a word, its sign included: `1e308,0,0` and `-1e308,0,0` gave the same motion. A rate just
/// below the bound is taken.
#[test]
fn an_initial_rate_whose_square_overflows_is_refused_on_every_route() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    calibrated(d);
    let runs: [&[&str]; 3] = [
        &["reconstruct", "--layout", "cal.csv", "-o", "m.csv"],
        &[
            "reconstruct",
            "--layout",
            "cal.csv",
            "--no-clocks",
            "-o",
            "m.csv",
        ],
        &[
            "evaluate",
            "--layout",
            "cal.csv",
            "--reference",
            "imp/reference.csv",
            "--json",
            "e.json",
        ],
    ];
    for rate in ["1e308,0,0", "-1e308,0,0", "0,0,-1e200", "1e154,1e154,1e154"] {
        for run in runs {
            let mut args = run.to_vec();
            let flag = format!("--initial-rate={rate}");
            args.extend(["--data", "imp/data.csv", &flag]);
            let line = refused(&gyrofree(&args, d), d, &["m.csv", "e.json"]);
            let expect = format!(
                "gyrofree: invalid value '{rate}' for '--initial-rate <INITIAL_RATE>': too large \
                 a rate: its square |Ω|² overflows"
            );
            assert!(line.starts_with(&expect), "{run:?}: {line}");
        }
    }
    let mut args = runs[0].to_vec();
    args.extend(["--data", "imp/data.csv", "--initial-rate=7e153,0,0"]);
    ok(&gyrofree(&args, d));
}

/// The timing route of `reconstruct` takes the layout's units and clocks from the one read of
/// the file: a layout given on a pipe (read once) is reconstructed timing-aware, with the same
/// output as from the file. It had read the file a second time, and found the pipe empty.
#[cfg(unix)]
#[test]
fn reconstruct_reads_a_clock_layout_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    calibrated(d);
    let from_file = gyrofree(
        &[
            "reconstruct",
            "--layout",
            "cal.csv",
            "--data",
            "imp/data.csv",
            "-o",
            "file.csv",
        ],
        d,
    );
    ok(&from_file);
    assert!(
        stderr(&from_file).contains("timing-aware"),
        "{}",
        stderr(&from_file)
    );
    let mut child = bin()
        .args([
            "reconstruct",
            "--layout",
            "/dev/stdin",
            "--data",
            "imp/data.csv",
            "-o",
            "pipe.csv",
        ])
        .current_dir(d)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let layout = std::fs::read(d.join("cal.csv")).unwrap();
    child.stdin.take().unwrap().write_all(&layout).unwrap();
    let out = child.wait_with_output().unwrap();
    ok(&out);
    assert!(
        stderr(&out).contains("timing-aware reconstruction with the clocks"),
        "{}",
        stderr(&out)
    );
    assert_eq!(
        std::fs::read(d.join("file.csv")).unwrap(),
        std::fs::read(d.join("pipe.csv")).unwrap()
    );
}

/// A clock period of the data's sample step or more (0.1 s at 62.5 Hz: milliseconds written
/// where seconds belong, or 1e308 s) is refused by `evaluate` and `reconstruct`, naming the
/// layout and the data (it had been read: a median error of 17.5 rad/s at 0.1 s, a fitted
/// reference delay of 4e63 ms at 1e100 s, no end at 1e308 s); a beat beyond ±1 (1e15: the
/// phase tracking had not finished) and a phase beyond ±1e6 cycles (1e20) are refused when the
/// layout is read; `calibrate-array`
/// refuses a `--clock-period` of the step or more (1e308 s had kept its clock search running).
#[test]
fn clocks_that_cannot_be_a_units_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    calibrated(d);
    let clean = std::fs::read_to_string(d.join("cal.csv")).unwrap();
    let header: Vec<&str> = clean.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let all: Vec<usize> = (1..clean.lines().count()).collect();
    let commands = [ARRAY_COMMANDS[0], ARRAY_COMMANDS[2]];
    // Each command with `text` as its layout `h.csv`: the command's name and its error line.
    let refusals = |text: String| -> Vec<(&str, String)> {
        std::fs::write(d.join("h.csv"), text).unwrap();
        commands
            .iter()
            .map(|cmd| {
                let mut args = cmd.to_vec();
                args.extend(["--layout", "h.csv"]);
                (
                    cmd[0],
                    refused(&gyrofree(&args, d), d, &["e.json", "m.csv"]),
                )
            })
            .collect()
    };
    for period in ["0.1", "1e308"] {
        for (cmd, line) in refusals(with_cells(&clean, &all, col("clock_period"), period)) {
            let expect = format!(
                "gyrofree: h.csv does not fit the data imp/data.csv: the clock period {period} s \
                 of unit 'imu1' is not below the data's sample step (0.016 s)"
            );
            assert!(line.starts_with(&expect), "{cmd}: {line}");
        }
    }
    // The period `calibrate-array` holds for the clocks it fits: the same rule.
    for period in ["0.1", "1e308"] {
        let out = gyrofree(
            &[
                "calibrate-array",
                "--layout",
                "imp/layout.csv",
                "--data",
                "imp/data.csv",
                "--clock-period",
                period,
                "-o",
                "c.csv",
            ],
            d,
        );
        let line = refused(&out, d, &["c.csv"]);
        let expect = format!(
            "gyrofree: --clock-period {period} s is not below the sample step of imp/data.csv \
             (0.016 s)"
        );
        assert!(line.starts_with(&expect), "{line}");
    }
    for (cmd, line) in refusals(with_cells(&clean, &all, col("clock_beat"), "1e15")) {
        assert!(
            line.starts_with("gyrofree: h.csv: the clock_beat 1e15 of unit 'imu1' is not within"),
            "{cmd}: {line}"
        );
    }
    // A phase beyond ±1e6 cycles (1e20: no fractional part left, it had been read as any
    // phase at all) is refused when the layout is read.
    for phase in ["1e20", "-1e300"] {
        for (cmd, line) in refusals(with_cells(&clean, &all, col("clock_phase"), phase)) {
            let expect =
                format!("gyrofree: h.csv: the clock_phase {phase} of unit 'imu1' is not within");
            assert!(line.starts_with(&expect), "{cmd}: {line}");
        }
    }
}
