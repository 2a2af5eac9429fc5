//! The real-array layer's files from a user's own exporter: the reference rate of `evaluate`
//! and `calibrate-array`, the timing table of `evaluate --timing`, the reference map of
//! `evaluate --reference-map`, the column map and the logger CSV of `import array-csv`, and
//! the MIMU4444BT binary of `import mimu4444bt`. Each variant is either read as the clean file
//! (the command writes the same bytes) or refused with exit code 2 and one sentence naming the
//! file (and line and column where one is at fault), with no output file created.

mod common;

use std::path::Path;

use common::{gyrofree, imported, ok, per_line, stderr};

/// What a variant must do.
#[derive(Clone, Debug)]
enum Expect {
    /// Read as the clean file: the same output bytes.
    Same,
    /// Refused: exit 2, one sentence containing this.
    Refused(&'static str),
    /// Either read (outputs finite) or refused (exit 2, one sentence): a value the file may hold.
    Either,
    /// Refused naming another file of the command (where the fault shows), with this text.
    RefusedIn(&'static str, &'static str),
}

/// `text` with cell `col` of data line `row` (1-based) replaced by `value`.
fn with_cell(text: &str, row: usize, col: usize, value: &str) -> String {
    per_line(text, |i, l| {
        if i != row {
            return l.to_owned();
        }
        let mut cells: Vec<&str> = l.split(',').collect();
        cells[col] = value;
        cells.join(",")
    })
}

/// `text` without column `col`, or with the columns in reverse order.
fn columns(text: &str, f: impl Fn(Vec<&str>) -> Vec<&str>) -> String {
    per_line(text, |_, l| f(l.split(',').collect()).join(","))
}

/// Bytes of a fixed pseudo-random sequence (a linear congruential generator: the same bytes
/// on every run).
fn noise_bytes(n: usize) -> Vec<u8> {
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (x >> 56) as u8
        })
        .collect()
}

/// The exporter variants of a clean CSV `text` whose column `time` (if any) holds increasing
/// times and column `num` numbers; `extra` is what an added column does, `missing` the
/// column dropped for the variant "a missing column" (required).
fn variants(
    text: &str,
    time: Option<usize>,
    num: usize,
    extra: Expect,
) -> Vec<(&'static str, Vec<u8>, Expect)> {
    use Expect::{Either, Refused, Same};
    let quote = |c: &str| format!("\"{c}\"");
    let mut v: Vec<(&'static str, String, Expect)> = vec![
        (
            "';' separators",
            text.replace(',', ";"),
            Refused("is one column whose names are separated by ';'"),
        ),
        (
            "tab separators",
            text.replace(',', "\t"),
            Refused("separated by tabs"),
        ),
        (
            "';' and a decimal comma",
            text.replace(',', ";").replace('.', ","),
            Refused("separated by ';'"),
        ),
        (
            "quoted names",
            per_line(text, |i, l| {
                if i == 0 {
                    l.split(',').map(quote).collect::<Vec<_>>().join(",")
                } else {
                    l.to_owned()
                }
            }),
            Same,
        ),
        (
            "quoted names and numbers",
            per_line(text, |_, l| {
                l.split(',').map(quote).collect::<Vec<_>>().join(",")
            }),
            Same,
        ),
        (
            "spaces around cells",
            per_line(text, |_, l| format!("  {}\t ", l.replace(',', " , "))),
            Same,
        ),
        (
            "blank lines",
            per_line(text, |i, l| {
                if i == 2 {
                    format!("\n   \n{l}")
                } else {
                    l.to_owned()
                }
            }) + "\n\n",
            Same,
        ),
        (
            "'#' comments",
            format!(
                "# exported by a logger\n{}",
                per_line(text, |i, l| {
                    if i == 3 {
                        format!("  # a note\n{l}")
                    } else {
                        l.to_owned()
                    }
                })
            ),
            Same,
        ),
        ("CRLF", text.replace('\n', "\r\n"), Same),
        ("BOM", format!("\u{feff}{text}"), Same),
        (
            "a separator at the end of each line",
            per_line(text, |_, l| format!("{l},")),
            Refused("header column"),
        ),
        (
            "a separator at the end of each row",
            per_line(text, |i, l| {
                if i == 0 {
                    l.to_owned()
                } else {
                    format!("{l},")
                }
            }),
            Refused("(a separator at the end of the line?)"),
        ),
        (
            "columns in another order",
            columns(text, |mut c| {
                c.reverse();
                c
            }),
            Same,
        ),
        (
            "an extra column",
            per_line(text, |i, l| {
                format!("{l},{}", if i == 0 { "temperature" } else { "21.5" })
            }),
            extra,
        ),
        (
            "a missing column",
            columns(text, |mut c| {
                c.remove(num);
                c
            }),
            Refused("no column"),
        ),
        (
            "NaN",
            with_cell(text, 5, num, "NaN"),
            Refused("'NaN' is not a finite number"),
        ),
        (
            "inf",
            with_cell(text, 5, num, "-inf"),
            Refused("'-inf' is not a finite number"),
        ),
        (
            "an empty cell",
            with_cell(text, 5, num, ""),
            Refused("the cell is empty"),
        ),
        ("a huge value", with_cell(text, 5, num, "1e308"), Either),
        (
            "a decimal comma in quotes",
            with_cell(text, 5, num, "\"0,5\""),
            Refused("gyrofree reads '.' as the decimal point"),
        ),
        (
            "a header only",
            text.lines().next().unwrap().to_owned() + "\n",
            Refused("no"),
        ),
        ("an empty file", String::new(), Refused("no header line")),
        (
            "a line of 10 MB",
            with_cell(text, 5, num, &"1".repeat(10 << 20)),
            Refused("longer than"),
        ),
    ];
    if let Some(tc) = time {
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let t_name = header[tc];
        let row = |k: usize| {
            text.lines()
                .nth(k)
                .unwrap()
                .split(',')
                .nth(tc)
                .unwrap()
                .to_owned()
        };
        v.extend([
            (
                "a unit in the time column's name",
                per_line(text, |i, l| {
                    if i == 0 {
                        l.replacen(t_name, &format!("{t_name} (s)"), 1)
                    } else {
                        l.to_owned()
                    }
                }),
                Refused("looks like it: name the column exactly"),
            ),
            (
                "a repeated time",
                with_cell(text, 4, tc, &row(3)),
                Refused("does not increase"),
            ),
            (
                "a time going back",
                with_cell(text, 4, tc, &row(2)),
                Refused("does not increase"),
            ),
        ]);
    }
    let mut out: Vec<(&'static str, Vec<u8>, Expect)> = v
        .into_iter()
        .map(|(n, t, e)| (n, t.into_bytes(), e))
        .collect();
    out.push(("random bytes", noise_bytes(64 << 10), Refused("")));
    out
}

/// Runs each variant of the file `name` (in `dir`) through `args`, which write `outputs`:
/// compared with the clean file's outputs, or refused cleanly with no output created.
fn sweep(
    dir: &Path,
    name: &str,
    cases: Vec<(&'static str, Vec<u8>, Expect)>,
    args: &[&str],
    outputs: &[&str],
) -> Vec<String> {
    let clean_bytes = std::fs::read(dir.join(name)).unwrap();
    ok(&gyrofree(args, dir));
    let clean: Vec<Vec<u8>> = outputs
        .iter()
        .map(|o| std::fs::read(dir.join(o)).unwrap())
        .collect();
    let mut failures = Vec::new();
    for (what, bytes, expect) in cases {
        for o in outputs {
            let p = dir.join(o);
            if p.is_dir() {
                std::fs::remove_dir_all(&p).unwrap();
            } else if p.exists() {
                std::fs::remove_file(&p).unwrap();
            }
        }
        std::fs::write(dir.join(name), &bytes).unwrap();
        let out = gyrofree(args, dir);
        let err = stderr(&out);
        let lines: Vec<&str> = err
            .trim_end()
            .lines()
            // Warnings, and `reconstruct`'s note of the route it takes, come before a refusal.
            .filter(|l| {
                !l.starts_with("gyrofree: warning:")
                    && !l.contains(": timing-aware reconstruction with ")
                    && !out.status.success()
            })
            .collect();
        let refused_in = |file: &str, needle: &str| {
            out.status.code() == Some(2)
                && lines.len() == 1
                && lines[0].starts_with(&format!("gyrofree: {file}"))
                && err.contains(needle)
                && !err.contains("panicked")
                && outputs.iter().all(|o| !dir.join(o).exists())
        };
        let same = || {
            out.status.success()
                && outputs
                    .iter()
                    .zip(&clean)
                    .all(|(o, c)| std::fs::read(dir.join(o)).ok().as_ref() == Some(c))
        };
        let refused_cleanly = |needle: &str| refused_in(name, needle);
        // No NaN, and no more `inf` than the clean output (a 1-σ the data do not determine is
        // written as inf by calibrate-array's --params, documented).
        let finite = || {
            out.status.success()
                && outputs.iter().zip(&clean).all(|(o, c)| {
                    let text = std::fs::read_to_string(dir.join(o)).unwrap_or_default();
                    let c = String::from_utf8_lossy(c);
                    !text.contains("NaN") && text.matches("inf").count() <= c.matches("inf").count()
                })
        };
        let good = match expect {
            Expect::Same => same(),
            Expect::Refused(needle) => refused_cleanly(needle),
            Expect::Either => finite() || refused_cleanly(""),
            Expect::RefusedIn(file, needle) => refused_in(file, needle),
        };
        if !good {
            failures.push(format!(
                "{name}, {what} (expected {expect:?}): exit {:?}, stderr: {}",
                out.status.code(),
                formats::excerpt(&err)
            ));
        }
    }
    std::fs::write(dir.join(name), clean_bytes).unwrap();
    failures
}

#[track_caller]
fn assert_none(failures: Vec<String>) {
    assert!(
        failures.is_empty(),
        "{} variants failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

const EVALUATE: [&str; 9] = [
    "evaluate",
    "--layout",
    "imp/layout.csv",
    "--data",
    "imp/data.csv",
    "--reference",
    "r.csv",
    "--json",
    "e.json",
];

/// The reference of `evaluate` and of `calibrate-array`, and milliseconds in its `t`.
#[test]
fn reference_files_read_as_the_clean_one_or_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let clean = std::fs::read_to_string(d.join("imp/reference.csv")).unwrap();
    std::fs::write(d.join("r.csv"), &clean).unwrap();
    let mut cases = variants(&clean, Some(0), 2, Expect::Same);
    cases.extend([
        (
            "t in milliseconds",
            per_line(&clean, |i, l| {
                if i == 0 {
                    return l.to_owned();
                }
                let (t, rest) = l.split_once(',').unwrap();
                format!("{},{rest}", t.parse::<f64>().unwrap() * 1000.0)
            })
            .into_bytes(),
            Expect::Refused("divide its t by 1000"),
        ),
        (
            "'Saturated' for 'saturated'",
            clean.replacen("saturated", "Saturated", 1).into_bytes(),
            Expect::Refused("column 'Saturated' looks like it"),
        ),
        (
            "a rate in deg/s named so",
            clean
                .replacen("ang_rate_y", "ang_rate_y [deg/s]", 1)
                .into_bytes(),
            Expect::Refused("with the values in rad/s"),
        ),
        (
            "'true' for a flag",
            with_cell(&clean, 7, 4, "true").into_bytes(),
            Expect::Refused("'true' is not 0 or 1"),
        ),
    ]);
    let mut failures = sweep(d, "r.csv", cases.clone(), &EVALUATE, &["e.json"]);
    let calibrate = [
        "calibrate-array",
        "--layout",
        "imp/layout.csv",
        "--data",
        "imp/data.csv",
        "--reference",
        "r.csv",
        "--until",
        "192",
        "--no-timing",
        "-o",
        "cal.csv",
        "--params",
        "params.csv",
    ];
    failures.extend(sweep(
        d,
        "r.csv",
        cases,
        &calibrate,
        &["cal.csv", "params.csv"],
    ));
    assert_none(failures);
}

/// The timing table of `evaluate --timing` and of `reconstruct --timing`: read and checked
/// against the data in the same words.
#[test]
fn timing_tables_read_as_the_clean_one_or_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let mut clean = String::from("t,imu1,imu2,imu3,imu4,imu5,imu6,imu7,imu8\n");
    for k in 0..8 {
        let t = 25.0 * k as f64;
        let offsets: Vec<String> = (0..8)
            .map(|u| format!("{}", 1e-4 * ((u * 3 + k) % 7) as f64))
            .collect();
        clean.push_str(&format!("{t},{}\n", offsets.join(",")));
    }
    std::fs::write(d.join("T.csv"), &clean).unwrap();
    let mut cases = variants(&clean, Some(0), 3, Expect::Same);
    for c in &mut cases {
        if c.0 == "a huge value" {
            c.2 = Expect::Refused("is not within the data's sample step");
        }
    }
    cases.push((
        "offsets in milliseconds",
        per_line(&clean, |i, l| {
            if i == 0 {
                return l.to_owned();
            }
            let (t, rest) = l.split_once(',').unwrap();
            let ms: Vec<String> = rest
                .split(',')
                .map(|v| format!("{}", v.parse::<f64>().unwrap() * 1000.0))
                .collect();
            format!("{t},{}", ms.join(","))
        })
        .into_bytes(),
        Expect::Refused("(if they are milliseconds, divide them by 1000)"),
    ));
    cases.push((
        "t in milliseconds",
        per_line(&clean, |i, l| {
            if i == 0 {
                return l.to_owned();
            }
            let (t, rest) = l.split_once(',').unwrap();
            format!("{},{rest}", t.parse::<f64>().unwrap() * 1000.0)
        })
        .into_bytes(),
        Expect::Refused("divide its t by 1000"),
    ));
    cases.push((
        "the times of another record",
        per_line(&clean, |i, l| {
            if i == 0 {
                return l.to_owned();
            }
            let (t, rest) = l.split_once(',').unwrap();
            format!("{},{rest}", t.parse::<f64>().unwrap() + 1000.0)
        })
        .into_bytes(),
        Expect::Refused(
            "T.csv does not fit the data imp/data.csv: the timing table covers t = 1000 … 1175 \
             s and the data t = 0 … 201.9 s: they do not overlap",
        ),
    ));
    let mut args = EVALUATE.to_vec();
    args[6] = "imp/reference.csv";
    args.extend(["--timing", "T.csv"]);
    let mut failures = sweep(d, "T.csv", cases.clone(), &args, &["e.json"]);
    let reconstruct = [
        "reconstruct",
        "--layout",
        "imp/layout.csv",
        "--data",
        "imp/data.csv",
        "--timing",
        "T.csv",
        "-o",
        "m.csv",
    ];
    failures.extend(sweep(d, "T.csv", cases, &reconstruct, &["m.csv"]));
    assert_none(failures);
}

/// The reference map of `evaluate --reference-map` (a `calibrate-array --params` CSV).
#[test]
fn reference_maps_read_as_the_clean_one_or_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let clean = "owner,parameter,value,sigma,unit\nreference,rotation_x,0.001,1e-5,rad\n\
                 reference,rotation_y,-0.002,1e-5,rad\nreference,rotation_z,0.008,1e-5,rad\n\
                 reference,delay,-0.0014,1e-5,s\nimu1_x,bias,0.1,0.01,m/s²\n\
                 imu2_x,bias,0.2,0.01,m/s²\n";
    std::fs::write(d.join("P.csv"), clean).unwrap();
    let mut cases = variants(clean, None, 2, Expect::Same);
    // The cell the generic variants change (line 6) is a bias's value, which the map does not
    // read: those variants read as the clean file; the value of a reference row is read.
    for c in &mut cases {
        if ["NaN", "inf", "an empty cell", "a decimal comma in quotes"].contains(&c.0) {
            c.2 = Expect::Same;
        }
    }
    cases.push((
        "NaN in a reference row",
        with_cell(clean, 3, 2, "NaN").into_bytes(),
        Expect::Refused("line 4, column 'value': 'NaN' is not a finite number"),
    ));
    cases.push((
        "a reference row twice",
        format!("{clean}reference,delay,0.1,0,s\n").into_bytes(),
        Expect::Refused("line 8: a second row 'reference,delay'"),
    ));
    let mut args = EVALUATE.to_vec();
    args[6] = "imp/reference.csv";
    args.extend(["--reference-map", "P.csv"]);
    assert_none(sweep(d, "P.csv", cases, &args, &["e.json"]));
}

/// The imported excerpt (in `imp/`) as a logger's CSV `log.csv` with the column map
/// `map.csv` of `import array-csv`, written into `d`; their texts.
fn logger_files(d: &Path) -> (String, String) {
    // The logger's file: its own names, the gyroscope's columns after the accelerometers'.
    let data = std::fs::read_to_string(d.join("imp/data.csv")).unwrap();
    let reference = std::fs::read_to_string(d.join("imp/reference.csv")).unwrap();
    let names: Vec<String> = data
        .lines()
        .next()
        .unwrap()
        .split(',')
        .skip(1)
        .map(str::to_owned)
        .collect();
    let mut log = String::from("time");
    let mut map = String::from("source,target,scale,offset\ntime,t,1,0\n");
    for (k, n) in names.iter().enumerate() {
        log.push_str(&format!(",ch{k}"));
        map.push_str(&format!("ch{k},{n},1,0\n"));
    }
    log.push_str(",gx,gy,gz\n");
    map.push_str("gx,ang_rate_x,1,0\ngy,ang_rate_y,1,0\ngz,ang_rate_z,1,0\n");
    for (d_line, r_line) in data.lines().zip(reference.lines()).skip(1) {
        let rate: Vec<&str> = r_line.split(',').skip(1).take(3).collect();
        log.push_str(&format!("{d_line},{}\n", rate.join(",")));
    }
    std::fs::write(d.join("log.csv"), &log).unwrap();
    std::fs::write(d.join("map.csv"), &map).unwrap();
    (log, map)
}

/// The logger CSV and the column map of `import array-csv`.
#[test]
fn logger_files_and_column_maps_read_as_the_clean_ones_or_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let (log, map) = logger_files(d);
    let args = [
        "import",
        "array-csv",
        "log.csv",
        "--layout",
        "imp/layout.csv",
        "--map",
        "map.csv",
        "--out",
        "out",
    ];
    let mut failures = sweep_dir(
        d,
        "log.csv",
        variants(&log, Some(0), 3, Expect::Same),
        &args,
    );
    let mut map_cases = variants(&map, None, 2, Expect::Refused("is none of source, target"));
    for c in &mut map_cases {
        match c.0 {
            // An empty scale is the default 1, which the clean map spells out.
            "an empty cell" => c.2 = Expect::Same,
            // A scale of 1e308 takes a value beyond the doubles: refused by the import.
            "a huge value" => {
                c.2 = Expect::RefusedIn("log.csv, line 2", "(the map's scale and offset) overflows")
            }
            // Without its scale column every scale is the default 1, as in the clean map.
            "a missing column" => c.2 = Expect::Same,
            _ => {}
        }
    }
    map_cases.push((
        "a misspelt column",
        map.replacen("scale", "scael", 1).into_bytes(),
        Expect::Refused("column 'scael' is none of source, target, scale, offset"),
    ));
    failures.extend(sweep_dir(d, "map.csv", map_cases, &args));
    assert_none(failures);
}

/// [`sweep`] for a command that writes the folder `out`: its files are compared one by one.
fn sweep_dir(
    dir: &Path,
    name: &str,
    cases: Vec<(&'static str, Vec<u8>, Expect)>,
    args: &[&str],
) -> Vec<String> {
    let outputs = ["out/layout.csv", "out/data.csv", "out/reference.csv"];
    sweep(dir, name, cases, args, &outputs)
}

/// `import mimu4444bt` on an empty file, a truncated one, another device's file and a CSV:
/// refused (or, cut inside the last packet, read up to it), and nothing written on refusal.
#[test]
fn mimu_recordings_that_are_cut_or_foreign() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let fx = Path::new(env!("CARGO_MANIFEST_DIR")).join("../arrays/tests/data/exp_1_excerpt.bin");
    let bytes = std::fs::read(&fx).unwrap();
    imported(d);
    let cases: [(&str, Vec<u8>, Option<&str>); 6] = [
        (
            "empty.bin",
            Vec::new(),
            Some("shorter than the 4-byte acknowledgement"),
        ),
        (
            "ack.bin",
            bytes[..3].to_vec(),
            Some("shorter than the 4-byte acknowledgement"),
        ),
        (
            "half.bin",
            bytes[..4 + 53].to_vec(),
            Some("no valid 106-byte packet"),
        ),
        (
            "csv.bin",
            std::fs::read(d.join("imp/data.csv")).unwrap(),
            Some("no valid 106-byte packet"),
        ),
        (
            "noise.bin",
            noise_bytes(1 << 20),
            Some("no valid 106-byte packet"),
        ),
        // Cut inside a packet: the packets before it, the rest counted as skipped.
        ("cut.bin", bytes[..4 + 106 * 500 + 50].to_vec(), None),
    ];
    for (name, content, refusal) in cases {
        std::fs::write(d.join(name), &content).unwrap();
        let target = format!("o-{name}");
        let out = gyrofree(&["import", "mimu4444bt", name, "--out", &target], d);
        match refusal {
            Some(needle) => {
                let err = stderr(&out);
                assert_eq!(out.status.code(), Some(2), "{name}: {err}");
                assert_eq!(err.trim_end().lines().count(), 1, "{name}: {err}");
                assert!(err.starts_with(&format!("gyrofree: {name}: ")), "{err}");
                assert!(err.contains(needle), "{name}: {err}");
                assert!(!d.join(&target).exists(), "{name}: the folder was created");
            }
            None => {
                ok(&out);
                let data = std::fs::read_to_string(d.join(&target).join("data.csv")).unwrap();
                assert_eq!(data.lines().count(), 501, "{name}");
                assert!(
                    stderr(&out).contains("500 packets, 50 bytes skipped"),
                    "{}",
                    stderr(&out)
                );
                // The packets read are the clean import's first 500 rows.
                let clean = std::fs::read_to_string(d.join("imp/data.csv")).unwrap();
                let head: Vec<&str> = clean.lines().take(501).collect();
                assert_eq!(data.lines().collect::<Vec<_>>(), head);
            }
        }
    }
}

/// A calibrated array layout (`calibrate-array -o`, with its `unit` column) read back by
/// `evaluate --layout`: the layout reader of crate `formats`, through the arrays layer.
#[test]
fn calibrated_layouts_read_back_as_the_clean_one_or_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    ok(&gyrofree(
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
        ],
        d,
    ));
    let clean = std::fs::read_to_string(d.join("cal.csv")).unwrap();
    assert!(clean.lines().next().unwrap().contains(",unit"), "{clean}");
    let mut cases = variants(&clean, None, 1, Expect::Refused("temperature"));
    for c in &mut cases {
        // A sensor at x = 1e308 m: the layout cannot serve (its rank collapses), which the
        // refusal names the layout for (it had named the data file).
        if c.0 == "a huge value" {
            c.2 = Expect::Refused("cal.csv: the layout's 12-column system [H G] has rank 1");
        }
    }
    cases.push((
        "a unit label in quotes with spaces",
        clean.replace(",imu3,", ", \" imu3 \" ,").into_bytes(),
        Expect::Same,
    ));
    let mut args = EVALUATE.to_vec();
    args[2] = "cal.csv";
    args[6] = "imp/reference.csv";
    assert_none(sweep(d, "cal.csv", cases, &args, &["e.json"]));
}

/// Data and reference both in milliseconds pass the check of one against the other: `evaluate`
/// and `calibrate-array` question the data's times as `reconstruct` does.
#[test]
fn data_in_milliseconds_is_questioned() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    let ms = |name: &str| {
        let text = std::fs::read_to_string(d.join("imp").join(name)).unwrap();
        let out = per_line(&text, |i, l| {
            if i == 0 {
                return l.to_owned();
            }
            let (t, rest) = l.split_once(',').unwrap();
            format!("{},{rest}", t.parse::<f64>().unwrap() * 1000.0)
        });
        std::fs::write(d.join(name), out).unwrap();
    };
    ms("data.csv");
    ms("reference.csv");
    // 15.999984375 s, to the rounding of the times multiplied by 1000.
    let warning = "gyrofree: warning: data.csv: the first two samples are 15.99998";
    let advice =
        "s apart: t is read in seconds (if the logger wrote milliseconds, divide t by 1000)";
    for args in [
        &[
            "evaluate",
            "--layout",
            "imp/layout.csv",
            "--data",
            "data.csv",
            "--reference",
            "reference.csv",
        ][..],
        &[
            "calibrate-array",
            "--layout",
            "imp/layout.csv",
            "--data",
            "data.csv",
            "--reference",
            "reference.csv",
            "--no-timing",
            "-o",
            "cal.csv",
        ][..],
    ] {
        let out = gyrofree(args, d);
        let err = stderr(&out);
        assert!(err.contains(warning) && err.contains(advice), "{err}");
    }
}

/// A layout with its positions in millimetres: every command that reads a layout warns, in
/// the same words, and goes on. The board's own ±9.45 mm would read as 9.45 m, below the
/// 10 m the warning starts at; the layout is that of a board three times as wide (28.35 mm).
#[test]
fn layouts_in_millimetres_are_questioned() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    imported(d);
    logger_files(d);
    let text = std::fs::read_to_string(d.join("imp/layout.csv")).unwrap();
    let mm = per_line(&text, |i, l| {
        if i == 0 {
            return l.to_owned();
        }
        let mut cells: Vec<String> = l.split(',').map(str::to_owned).collect();
        for c in &mut cells[1..4] {
            // The board in millimetres (±9.45 mm read as metres).
            *c = format!("{}", c.parse::<f64>().unwrap() * 1000.0);
        }
        cells.join(",")
    });
    std::fs::write(d.join("mm.csv"), mm).unwrap();
    let warning = "gyrofree: warning: mm.csv: sensor 'imu1_x' has a coordinate of 9.45 m: \
                   positions are read in metres (if they are millimetres, divide x, y and z by \
                   1000)";
    let commands: [&[&str]; 4] = [
        &[
            "reconstruct",
            "--layout",
            "mm.csv",
            "--data",
            "imp/data.csv",
            "--no-clocks",
            "-o",
            "m.csv",
        ],
        &[
            "evaluate",
            "--layout",
            "mm.csv",
            "--data",
            "imp/data.csv",
            "--reference",
            "imp/reference.csv",
        ],
        &[
            "calibrate-array",
            "--layout",
            "mm.csv",
            "--data",
            "imp/data.csv",
            "--reference",
            "imp/reference.csv",
            "--until",
            "192",
            "--no-timing",
            "-o",
            "cal.csv",
        ],
        &[
            "import",
            "array-csv",
            "log.csv",
            "--layout",
            "mm.csv",
            "--map",
            "map.csv",
            "--out",
            "out",
        ],
    ];
    for args in commands {
        let out = gyrofree(args, d);
        let err = stderr(&out);
        assert_eq!(err.matches(warning).count(), 1, "{}: {err}", args[0]);
    }
}

/// A write that fails part way (data.csv leads to `/dev/full`): none of the three files is put
/// in place, and earlier files in the folder are untouched (the layout had been renamed into
/// place before the data failed).
#[cfg(target_os = "linux")]
#[test]
fn an_import_that_fails_while_writing_puts_no_file_in_place() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let fx = Path::new(env!("CARGO_MANIFEST_DIR")).join("../arrays/tests/data/exp_1_excerpt.bin");
    let out_dir = d.join("imp");
    std::fs::create_dir(&out_dir).unwrap();
    std::fs::write(out_dir.join("reference.csv"), "an earlier file\n").unwrap();
    std::os::unix::fs::symlink("/dev/full", out_dir.join("data.csv")).unwrap();
    let out = gyrofree(
        &["import", "mimu4444bt", fx.to_str().unwrap(), "--out", "imp"],
        d,
    );
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("cannot write imp/data.csv"),
        "{}",
        stderr(&out)
    );
    assert!(
        !out_dir.join("layout.csv").exists(),
        "layout.csv was put in place"
    );
    assert_eq!(
        std::fs::read_to_string(out_dir.join("reference.csv")).unwrap(),
        "an earlier file\n"
    );
    let names: Vec<_> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names.len(), 2, "temporary files left: {names:?}");
}
