//! The head-impact commands end to end: `filter`, `impact`, `export iso-mme`, `import iso-mme`
//! and `demo --impact`, with the criteria of reconstructed motions against the true ones.

mod common;

use std::path::Path;
use std::process::Output;

use common::{gyrofree, ok};

use formats::{DataWriter, MotionWriter, read_data, read_motion, write_layout};
use kinematics::{Layout, Vec3};
use simgen::SensorNoise;
use simgen::impact::HeadImpact;

fn assert_bad_input(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "one sentence: {err}");
    assert!(err.contains(needle), "'{needle}' not in: {err}");
}

/// The number after `"key":` in a flat JSON object.
fn json_number(text: &str, key: &str) -> f64 {
    let pat = format!("\"{key}\": ");
    let start = text
        .find(&pat)
        .unwrap_or_else(|| panic!("no key {key} in {text}"))
        + pat.len();
    let rest = &text[start..];
    let end = rest.find([',', '\n']).unwrap();
    rest[..end].trim().parse().unwrap()
}

fn write_motion(path: &Path, t: &[f64], m: &[kinematics::Motion]) {
    let mut w = MotionWriter::new(std::fs::File::create(path).unwrap(), &[]).unwrap();
    for (t, m) in t.iter().zip(m) {
        w.write(*t, m, &[]).unwrap();
    }
    w.finish().unwrap();
}

fn write_sim(dir: &Path, name: &str, layout: &Layout, hit: &HeadImpact, seed: u64) -> Vec<f64> {
    let rec = hit.generate().unwrap();
    let mut f = std::fs::File::create(dir.join(format!("{name}_layout.csv"))).unwrap();
    write_layout(&mut f, layout, false, None).unwrap();
    let data = simgen::sensor_outputs(
        layout,
        &rec.motion,
        SensorNoise::Gaussian { sigma: 0.1 },
        seed,
    );
    let mut w = DataWriter::new(
        std::fs::File::create(dir.join(format!("{name}_data.csv"))).unwrap(),
        layout.names(),
    )
    .unwrap();
    for (t, row) in rec.t.iter().zip(&data) {
        w.write(*t, row).unwrap();
    }
    w.finish().unwrap();
    write_motion(&dir.join(format!("{name}_true.csv")), &rec.t, &rec.motion);
    rec.t
}

#[test]
fn impact_writes_the_keys_of_the_issue_and_agrees_with_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let hit = HeadImpact::random(3);
    let rec = hit.generate().unwrap();
    write_motion(&dir.path().join("m.csv"), &rec.t, &rec.motion);
    let out = gyrofree(
        &[
            "impact",
            "--motion",
            "m.csv",
            "--point",
            "0.01,-0.02,0.03",
            "--json",
            "r.json",
            "--svg-dir",
            "plots",
        ],
        dir.path(),
    );
    let table = ok(&out);
    assert!(
        table.contains("HIC15") && table.contains("DAMAGE"),
        "{table}"
    );
    let text = std::fs::read_to_string(dir.path().join("r.json")).unwrap();
    let opts = impact::Options {
        point: Vec3::new(0.01, -0.02, 0.03),
        ..impact::Options::default()
    };
    let r = impact::evaluate(&rec.t, &rec.motion, &opts).unwrap();
    let keys: [(&str, f64); 11] = [
        ("hic15", r.hic15.value),
        ("hic15_t1", r.hic15.t1),
        ("hic15_t2", r.hic15.t2),
        ("hic36", r.hic36.value),
        ("hic36_t1", r.hic36.t1),
        ("hic36_t2", r.hic36.t2),
        ("bric", r.bric.value),
        ("damage", r.damage.value),
        ("peak_accel_g", r.peak_accel_g.value),
        ("peak_ang_rate", r.peak_ang_rate.value),
        ("peak_ang_accel", r.peak_ang_accel.value),
    ];
    for (k, v) in keys {
        // The JSON holds the shortest round-trip text of every number.
        assert_eq!(json_number(&text, k), v, "{k}");
    }
    for f in ["accel.svg", "ang_rate.svg", "ang_accel.svg"] {
        let s = std::fs::read_to_string(dir.path().join("plots").join(f)).unwrap();
        assert!(s.starts_with("<svg") && s.contains("polyline"), "{f}");
    }
    let out = gyrofree(
        &["impact", "--motion", "m.csv", "--json", "m.csv"],
        dir.path(),
    );
    assert_bad_input(&out, "same file");
    let out = gyrofree(
        &[
            "impact", "--motion", "m.csv", "--axes", "x,y,-z", "--json", "x.json",
        ],
        dir.path(),
    );
    assert_bad_input(&out, "left-handed");
    assert!(!dir.path().join("x.json").exists());
}

#[test]
fn filter_every_column_but_t() {
    let dir = tempfile::tempdir().unwrap();
    let dt = 1e-4;
    let t: Vec<f64> = (0..800).map(|i| i as f64 * dt).collect();
    let a: Vec<f64> = t
        .iter()
        .map(|t| (t * 900.0).sin() * 5.0 + (t * 20000.0).sin())
        .collect();
    let b: Vec<f64> = t
        .iter()
        .map(|t| if *t > 0.03 { 100.0 } else { 0.0 })
        .collect();
    let mut csv = String::from("# a comment\nt,a,b\n");
    for i in 0..t.len() {
        csv.push_str(&format!(
            "{},{},{}\n",
            formats::fmt_f64(t[i]),
            formats::fmt_f64(a[i]),
            b[i]
        ));
    }
    std::fs::write(dir.path().join("x.csv"), csv).unwrap();
    ok(&gyrofree(
        &["filter", "--cfc", "D", "--in", "x.csv", "--out", "y.csv"],
        dir.path(),
    ));
    let text = std::fs::read_to_string(dir.path().join("y.csv")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let opts = impact::FilterOptions::default();
    let fa = impact::cfc::filter_uniform(&a, dt, 60.0, &opts).unwrap();
    let fb = impact::cfc::filter_uniform(&b, dt, 60.0, &opts).unwrap();
    for i in 0..t.len() {
        assert_eq!(rows[i][0], t[i]);
        assert_eq!(rows[i][1], fa[i]);
        assert_eq!(rows[i][2], fb[i]);
    }
    assert_bad_input(
        &gyrofree(
            &["filter", "--cfc", "E", "--in", "x.csv", "--out", "z.csv"],
            dir.path(),
        ),
        "letters",
    );
    assert_bad_input(
        &gyrofree(
            &["filter", "--cfc", "60", "--in", "x.csv", "--out", "./x.csv"],
            dir.path(),
        ),
        "same file",
    );
    assert_bad_input(
        &gyrofree(
            &["filter", "--cfc", "3000", "--in", "x.csv", "--out", "z.csv"],
            dir.path(),
        ),
        "Nyquist",
    );
    std::fs::write(dir.path().join("u.csv"), "t,a\n0,1\n0.1,2\n0.3,3\n").unwrap();
    assert_bad_input(
        &gyrofree(
            &["filter", "--cfc", "1", "--in", "u.csv", "--out", "z.csv"],
            dir.path(),
        ),
        "uniformly",
    );
    assert!(!dir.path().join("z.csv").exists());
    // A reconstruct output: diagnostics copied with --keep, refused without.
    std::fs::write(
        dir.path().join("r.csv"),
        "t,a,separation\n0,1,inf\n0.001,2,0.5\n0.002,3,inf\n",
    )
    .unwrap();
    assert_bad_input(
        &gyrofree(
            &["filter", "--cfc", "60", "--in", "r.csv", "--out", "z.csv"],
            dir.path(),
        ),
        "--keep separation",
    );
    ok(&gyrofree(
        &[
            "filter",
            "--cfc",
            "60",
            "--in",
            "r.csv",
            "--out",
            "z.csv",
            "--keep",
            "separation",
        ],
        dir.path(),
    ));
    let z = std::fs::read_to_string(dir.path().join("z.csv")).unwrap();
    assert!(z.lines().nth(2).unwrap().ends_with(",inf"), "{z}");
}

#[test]
fn iso_mme_export_then_import_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let hit = HeadImpact::default();
    let rec = hit.generate().unwrap();
    write_motion(&d.join("m.csv"), &rec.t, &rec.motion);
    ok(&gyrofree(
        &[
            "export", "iso-mme", "--motion", "m.csv", "--out", "T1", "--test", "T1",
        ],
        d,
    ));
    for f in [
        "T1/T1.mme",
        "T1/Channel/T1.chn",
        "T1/Channel/T1.001",
        "T1/Channel/T1.009",
    ] {
        assert!(d.join(f).exists(), "{f}");
    }
    let chn = std::fs::read_to_string(d.join("T1/Channel/T1.chn")).unwrap();
    assert!(
        chn.contains("11HEAD000000ACXA") && chn.contains("11HEAD000000AVZD"),
        "{chn}"
    );
    std::fs::write(
        d.join("map.csv"),
        "name,code\nax,11HEAD000000ACXA\naz,11HEAD000000ACZA\n",
    )
    .unwrap();
    ok(&gyrofree(
        &[
            "import", "iso-mme", "T1", "--map", "map.csv", "--data", "back.csv",
        ],
        d,
    ));
    let layout = Layout::new(vec![
        kinematics::Sensor::new("ax", Vec3::zeros(), Vec3::x()).unwrap(),
        kinematics::Sensor::new("az", Vec3::zeros(), Vec3::z()).unwrap(),
    ])
    .unwrap();
    let back = read_data(d.join("back.csv"), &layout, formats::DataMatch::default()).unwrap();
    let ch = impact::criteria::channels(&rec.t, &rec.motion, &impact::Options::default()).unwrap();
    assert_eq!(back.t.len(), rec.t.len());
    for i in 0..rec.t.len() {
        assert!((back.t[i] - rec.t[i]).abs() < 1e-12);
        assert_eq!(back.rows[i][0], ch.accel[i].x); // bit for bit through the text
        assert_eq!(back.rows[i][1], ch.accel[i].z);
    }
    // A map naming an angular-velocity channel is refused by its unit.
    std::fs::write(d.join("map2.csv"), "name,code\nw,11HEAD000000AVXD\n").unwrap();
    assert_bad_input(
        &gyrofree(
            &[
                "import", "iso-mme", "T1", "--map", "map2.csv", "--data", "w.csv",
            ],
            d,
        ),
        "not an acceleration",
    );
    std::fs::write(d.join("map3.csv"), "name,code\nw,11HEAD000000ACXB\n").unwrap();
    assert_bad_input(
        &gyrofree(
            &[
                "import", "iso-mme", "T1", "--map", "map3.csv", "--data", "w.csv",
            ],
            d,
        ),
        "no channel",
    );
    assert_bad_input(
        &gyrofree(
            &[
                "export", "iso-mme", "--motion", "m.csv", "--out", "T2", "--test", "a b",
            ],
            d,
        ),
        "--test",
    );
}

#[test]
fn demo_impact_runs_and_compares() {
    let dir = tempfile::tempdir().unwrap();
    let out = gyrofree(&["demo", "--impact", "--out", "d"], dir.path());
    let text = ok(&out);
    assert!(
        text.contains("3-2-2-2") && text.contains("general-12"),
        "{text}"
    );
    let truth = std::fs::read_to_string(dir.path().join("d/impact_true.json")).unwrap();
    for pkg in ["3-2-2-2", "general-12"] {
        let r = std::fs::read_to_string(dir.path().join(format!("d/impact_{pkg}.json"))).unwrap();
        for k in ["hic15", "bric"] {
            let (a, b) = (json_number(&r, k), json_number(&truth, k));
            assert!((a - b).abs() <= 0.02 * b, "{pkg} {k}: {a} vs {b}");
        }
        assert!(
            dir.path()
                .join(format!("d/impact_{pkg}_plots/accel.svg"))
                .exists()
        );
    }
}

/// The table of docs/impact.md: five random head impacts, each recorded by the 3-2-2-2 preset
/// and by a 12-sensor general layout with 0.1 m/s² noise, reconstructed by `gyrofree
/// reconstruct` (default solver) and evaluated by `gyrofree impact`. Run with
/// `cargo test -p gyrofree --test impact reconstructed_criteria_table -- --nocapture`.
#[test]
fn reconstructed_criteria_table() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let packages = [
        (
            "3-2-2-2",
            layouts::three_two_two_two(layouts::DEFAULT_ARM).unwrap(),
        ),
        ("general-12", simgen::random_layout(12, 0.05, 11)),
    ];
    println!(
        "| impact | package | HIC15 true | HIC15 rec. | diff | BrIC true | BrIC rec. | diff | DAMAGE diff |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for seed in 0..5u64 {
        let hit = HeadImpact::random(seed);
        for (name, layout) in &packages {
            let tag = format!("s{seed}_{name}");
            write_sim(d, &tag, layout, &hit, seed);
            ok(&gyrofree(
                &[
                    "reconstruct",
                    "--layout",
                    &format!("{tag}_layout.csv"),
                    "--data",
                    &format!("{tag}_data.csv"),
                    "--initial-rate",
                    "0,0,0",
                    "-o",
                    &format!("{tag}_rec.csv"),
                ],
                d,
            ));
            let mut r = Vec::new();
            for which in ["true", "rec"] {
                ok(&gyrofree(
                    &[
                        "impact",
                        "--motion",
                        &format!("{tag}_{which}.csv"),
                        "--json",
                        &format!("{tag}_{which}.json"),
                    ],
                    d,
                ));
                r.push(std::fs::read_to_string(d.join(format!("{tag}_{which}.json"))).unwrap());
            }
            let v = |k: &str| (json_number(&r[0], k), json_number(&r[1], k));
            let (h0, h1) = v("hic15");
            let (b0, b1) = v("bric");
            let (d0, d1) = v("damage");
            println!(
                "| {seed} | {name} | {h0:.1} | {h1:.1} | {:+.3} % | {b0:.4} | {b1:.4} | {:+.3} % | {:+.3} % |",
                100.0 * (h1 - h0) / h0,
                100.0 * (b1 - b0) / b0,
                100.0 * (d1 - d0) / d0
            );
            assert!(
                (h1 - h0).abs() <= 0.02 * h0,
                "seed {seed} {name}: HIC15 {h1} vs {h0}"
            );
            assert!(
                (b1 - b0).abs() <= 0.02 * b0,
                "seed {seed} {name}: BrIC {b1} vs {b0}"
            );
            let m = read_motion(d.join(format!("{tag}_rec.csv"))).unwrap();
            assert_eq!(m.t.len(), hit.samples());
        }
    }
}
