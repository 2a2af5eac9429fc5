//! The calibration part of `gyrofree paper`: the paper's cases 1–3 (pp. 9–10) rerun with
//! seeded random numbers and printed beside the paper's results, plus Fig. 1 (the simulated
//! signal) and Fig. 2 (exact minus predicted measurement) as SVG.
//!
//! True sensor R = 0.3 e_x, s = e_y; the paper's initial guess; the paper's motion (100 samples,
//! dt = 1 s). The data are always the true sensor's output under the true motion; case 1 and 3
//! disturb the motion the calibration is given, case 2 the data.

use std::path::Path;

use calib::{CalibOptions, Calibration, calibrate};
use kinematics::{Motion, Sensor, SensorModel, Vec3};
use simgen::{MotionOptions, MotionProfile, Perturbation, generate_motion};

use crate::error::{CliResult, failure};
use crate::plot::{Series, line_plot};

/// Seed of every random draw of this part (the paper's own random numbers are unknown).
pub const SEED: u64 = 1;

/// The paper's true sensor.
pub fn truth() -> Sensor {
    Sensor::new("a1", Vec3::new(0.3, 0.0, 0.0), Vec3::y()).expect("valid")
}

/// The paper's known (initial) geometry: R = 0.3111 m along [0.9985 0.0272 0.0470],
/// s = [−0.1766 0.9810 0.0801].
pub fn initial() -> Sensor {
    let r = Vec3::new(0.9985, 0.0272, 0.0470);
    Sensor::new(
        "a1",
        r / r.norm() * 0.3111,
        Vec3::new(-0.1766, 0.9810, 0.0801),
    )
    .expect("valid")
}

fn motion(perturbation: Perturbation) -> CliResult<Vec<Motion>> {
    let opts = MotionOptions {
        seed: SEED,
        perturbation,
        ..MotionOptions::paper()
    };
    generate_motion(&MotionProfile::paper(), &opts)
        .map(|r| r.motion)
        .map_err(|e| failure(format!("cannot generate the paper's motion: {e}")))
}

/// One row of the paper's table: what was disturbed, which samples, the paper's numbers.
struct Case {
    case: &'static str,
    disturbance: &'static str,
    rows: (usize, usize),
    rows_label: &'static str,
    paper_r: Option<[f64; 3]>,
    paper_s: Option<[f64; 3]>,
}

/// The true sensor's output under `m` with uniform noise ±half_width, seeded.
fn noisy(truth: &Sensor, m: &[Motion], half_width: f64) -> CliResult<Vec<f64>> {
    let layout =
        kinematics::Layout::new(vec![truth.clone()]).map_err(|e| failure(e.to_string()))?;
    Ok(simgen::sensor_outputs(
        &layout,
        m,
        simgen::SensorNoise::Uniform { half_width },
        SEED,
    )
    .into_iter()
    .map(|row| row[0])
    .collect())
}

fn fmt3(v: &[f64; 3]) -> String {
    format!("[{:7.4} {:7.4} {:7.4}]", v[0], v[1], v[2])
}

/// Prints this part's table and writes its figures into `out`.
pub fn run(out: &Path) -> CliResult {
    let truth = truth();
    let initial = initial();
    let exact = motion(Perturbation::default())?;
    let y: Vec<f64> = exact.iter().map(|m| truth.output(m)).collect();
    let amp = motion(Perturbation {
        amplitude: 0.01,
        frequency_factor: 1.0,
    })?;
    let f102 = motion(Perturbation {
        amplitude: 0.0,
        frequency_factor: 1.02,
    })?;
    let f101 = motion(Perturbation {
        amplitude: 0.0,
        frequency_factor: 1.01,
    })?;
    let y25 = noisy(&truth, &exact, 0.25)?;
    let y01 = noisy(&truth, &exact, 0.01)?;

    let first = (0, 30);
    let last = (70, 100);
    let all = (0, 100);
    let cases: Vec<(Case, &[Motion], &[f64])> = vec![
        (
            Case {
                case: "1",
                disturbance: "motion amplitudes ±0.01",
                rows: first,
                rows_label: "first 30",
                paper_r: Some([0.2903, 0.0012, -0.0022]),
                paper_s: Some([0.0045, 1.0000, -0.0030]),
            },
            &amp,
            &y,
        ),
        (
            Case {
                case: "1",
                disturbance: "motion amplitudes ±0.01",
                rows: last,
                rows_label: "last 30",
                paper_r: Some([0.3080, 0.0044, -0.0036]),
                paper_s: Some([-0.0038, 1.0000, 0.0034]),
            },
            &amp,
            &y,
        ),
        (
            Case {
                case: "1",
                disturbance: "motion amplitudes ±0.01",
                rows: all,
                rows_label: "all 100",
                paper_r: Some([0.2877, -0.0051, -0.0017]),
                paper_s: Some([0.0001, 1.0000, -0.0025]),
            },
            &amp,
            &y,
        ),
        (
            Case {
                case: "2",
                disturbance: "output noise ±0.25",
                rows: all,
                rows_label: "all 100",
                paper_r: None,
                paper_s: None,
            },
            &exact,
            &y25,
        ),
        (
            Case {
                case: "2",
                disturbance: "output noise ±0.01",
                rows: all,
                rows_label: "all 100",
                paper_r: Some([0.2981, 0.0017, 0.0115]),
                paper_s: Some([-0.0022, 1.0000, 0.0030]),
            },
            &exact,
            &y01,
        ),
        (
            Case {
                case: "3",
                disturbance: "frequencies ×1.02",
                rows: first,
                rows_label: "first 30",
                paper_r: Some([0.3084, 0.0042, 0.0013]),
                paper_s: Some([0.0041, 1.0000, -0.0054]),
            },
            &f102,
            &y,
        ),
        (
            Case {
                case: "3",
                disturbance: "frequencies ×1.02",
                rows: last,
                rows_label: "last 30",
                paper_r: Some([0.1849, 0.0163, -0.2595]),
                paper_s: Some([-0.1362, 0.9855, 0.1013]),
            },
            &f102,
            &y,
        ),
        (
            Case {
                case: "3",
                disturbance: "frequencies ×1.01",
                rows: all,
                rows_label: "all 100",
                paper_r: Some([0.2184, -0.0131, -0.0725]),
                paper_s: Some([-0.0173, 0.9985, 0.0518]),
            },
            &f101,
            &y,
        ),
    ];

    println!("# Calibration of one accelerometer (paper pp. 9–10), seed {SEED}");
    println!(
        "# truth R = [0.3 0 0] m, s = [0 1 0]; initial guess R = {}, s = {}",
        fmt3(&initial.position().into()),
        fmt3(&initial.direction().into())
    );
    println!(
        "{:<4} {:<24} {:<9} {:<26} {:<26} {:>4} {:>10} {:>8} {:>9} {:>9} | {:<26} {:<26}",
        "case",
        "disturbance",
        "data",
        "our R (m)",
        "our s",
        "iter",
        "resid RMS",
        "cond",
        "|ΔR| (m)",
        "1-σ |R|",
        "paper's R (m)",
        "paper's s"
    );
    let opts = CalibOptions::default();
    for (c, m, yy) in &cases {
        let (a, b) = c.rows;
        let paper_r = c
            .paper_r
            .map_or("no usable result".to_string(), |v| fmt3(&v));
        let paper_s = c.paper_s.map_or("—".to_string(), |v| fmt3(&v));
        let res: Result<Calibration, _> = calibrate(&initial, &m[a..b], &yy[a..b], &opts);
        match res {
            Ok(cal) => {
                let p = cal.sensor.position();
                let s = cal.sensor.direction();
                println!(
                    "{:<4} {:<24} {:<9} {:<26} {:<26} {:>3}{} {:>10.3e} {:>8.1e} {:>9.4} {:>9.4} | {:<26} {:<26}",
                    c.case,
                    c.disturbance,
                    c.rows_label,
                    fmt3(&p.into()),
                    fmt3(&s.into()),
                    cal.iterations,
                    if cal.converged { " " } else { "*" },
                    cal.residual_rms,
                    cal.condition,
                    (p - truth.position()).norm(),
                    cal.uncertainty
                        .as_ref()
                        .map_or(f64::NAN, |u| u.sigma_position.norm()),
                    paper_r,
                    paper_s
                );
            }
            Err(e) => println!(
                "{:<4} {:<24} {:<9} {:<53} {:>45} | {:<26} {:<26}",
                c.case,
                c.disturbance,
                c.rows_label,
                format!("error: {e}"),
                "",
                paper_r,
                paper_s
            ),
        }
    }
    println!("# * = iteration cap reached without meeting a stopping rule (50 Gauss–Newton steps)");

    let t: Vec<f64> = (0..exact.len()).map(|i| i as f64).collect();
    line_plot(
        &out.join("fig1_calibration_signal.svg"),
        "Fig. 1: output of the accelerometer (R = 0.3 e_x, s = e_y) under the paper's motion",
        "sample",
        "output (m/s²)",
        &[Series {
            label: "ideal output p",
            points: t.iter().copied().zip(y.iter().copied()).collect(),
        }],
    )?;
    let diff = |m: &[Motion]| -> Vec<(f64, f64)> {
        t.iter()
            .zip(y.iter().zip(m))
            .map(|(&ti, (yi, mi))| (ti, yi - initial.output(mi)))
            .collect()
    };
    line_plot(
        &out.join("fig2_calibration_difference.svg"),
        "Fig. 2: exact minus predicted measurement (initial geometry, disturbed motion)",
        "sample",
        "difference (m/s²)",
        &[
            Series {
                label: "case 1: amplitudes ±0.01",
                points: diff(&amp),
            },
            Series {
                label: "case 3: frequencies ×1.02",
                points: diff(&f102),
            },
        ],
    )?;
    println!(
        "# figures: {} and {}",
        out.join("fig1_calibration_signal.svg").display(),
        out.join("fig2_calibration_difference.svg").display()
    );
    Ok(())
}
