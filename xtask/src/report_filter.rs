//! `cargo xtask report-filter`: the recursive estimators (`filter`, `smoother`) against the
//! per-sample solvers and the bounds; every table of docs/filtering.md.
//!
//! - **smooth**: N ∈ {7, 8, 9, 10, 12, 16} × `--layouts` random layouts (cube of half-side
//!   0.3 m), a smooth motion per layout (three sines per component up to 2 Hz, |Ω̇| ≤ 10 rad/s²,
//!   a random initial rate of 1–5 rad/s, 500 Hz, `--samples` samples, exact integral), white
//!   noise σ = 0.01 m/s². `smoother` and `filter` run with **no option** (noise level, q and
//!   start from the data); `ml` and `auto` get the true initial rate and σ. Entry: mean |ΔΩ|² /
//!   mean per-sample CRB for N ≥ 9 (samples with a finite bound), RMS |ΔΩ| (rad/s) for N < 9.
//! - **impact**: the same N × `simgen::impact::HeadImpact::random` pulses (3–10 krad/s²,
//!   10–20 ms, 10–20 kHz, Ω₀ = 0), σ = 0.01 m/s²; entry: the error of the peak |Ω| (rad/s,
//!   mean over pulses) and the RMS |ΔΩ|.
//! - **process**: motions drawn from the filter's own model (`simgen::process`, q = 10³ rad²/s⁵,
//!   500 Hz, 400 samples, prior Ω ~ N((2, −1, 3), 0.05²), Ω̇ ~ N(0, 5²)), N = 9, 10, 12; the
//!   filter with the true prior, q and σ: its MSE over the posterior CRB (Tichavský's recursion
//!   along each trajectory, averaged) and the mean NEES of Ω (normalised by the reported
//!   per-component variances; 3 when consistent). Also the smoother, and the filter with q
//!   chosen from the data.
//! - **sign**: `--starts` random starts (layout, motion, noise) at N = 9, 10, 12, 16 and 7, 8,
//!   smoother without an initial rate: the share with the right sign at mid-record.
//! - **auto**: the per-sample `auto` solver at N = 10, σ = 0.01 m/s², on the `--layouts`
//!   layouts of the smooth table (same seeds, same motions, the true initial rate and σ given):
//!   per layout, mean |ΔΩ|² / mean per-sample CRB (samples with a finite bound) and the share
//!   of samples whose squared error exceeds 10× their bound, against the target of ≤ 1.1× the
//!   bound on every layout; for reference, the same ratio for the per-sample maximum-likelihood
//!   refinement started from the true Ω at every sample (the local minimum of the true basin,
//!   which no per-sample estimate can be expected to beat), and the share of samples where
//!   `auto` reports another minimum than that one (the branch jumps). With `--draws D` each
//!   layout is run on D noise draws of the same motion (the first one the smooth table's) and
//!   the ratios pool the D × `--samples` samples (sum of squared errors over sum of bounds);
//!   the smallest and largest single-draw ratio are printed beside them, and the ML's squared
//!   error is split into squared bias (unbiased from the D draws of each sample) and scatter.
//!   The last column is the second-order Bhattacharyya bound summed over the same samples
//!   over the summed CRB (`CrbModel::bhattacharyya_rate_mse`): what an unbiased per-sample
//!   estimator cannot beat once the model's curvature in Ω is counted. The two columns after
//!   it are the second-order mean squared error of the per-sample ML and of the bias-corrected
//!   ML (`CrbModel::second_order_rate`, order σ⁴ of the perturbation expansion), summed the
//!   same way: the prediction for the reference column, and what no per-sample estimator
//!   unbiased to second order beats to that order. With `--draws D > 1` a second table checks
//!   the expansion on the samples where it should hold (predicted ML excess at most 5 % of the
//!   bound): there the truth-started ML's measured MSE against its second-order value, and the
//!   same for that ML corrected by its second-order bias at the estimate (`Ω̂ − b(Ω̂)` where
//!   the expansion holds at `Ω̂`, `Ω̂` elsewhere), with that corrected ML over all samples.
//!   Then `--starts` random N = 10 records against the bounds of `recon::auto`'s property
//!   test (which covers N = 11, 12).
//! - **exact9**: nine sensors on the paper's motion (600 samples at 1 s, 0.1 s, 10 ms;
//!   layouts `random_layout(9, 0.3, 1000 + k)` for `k` < `--records`, from rest for even `k`,
//!   from a random rate for odd `k`), noise-free and with σ = 10⁻², 10⁻³, 10⁻⁴ m/s² (half as
//!   many records): the samples more than 1e-6 off, the mean |ΔΩ|², and the records taken as
//!   noise-free by the likelihood in the limit of vanishing noise (`recon::kalman`, module
//!   `exact`).
//! - **speed**: CPU seconds (from /proc/self/stat) of the filter and the smoother at N = 12 on
//!   200 000 samples with q, σ and the initial rate given, and with nothing given.
//! - `--memory K`: streams K generated samples (N = 12) through the smoother, the output
//!   consumed in chunks, and prints the peak resident memory (VmHWM); run it under
//!   `/usr/bin/time -v` for the independent figure.
//!
//! Flags: `--layouts L` (default 3), `--samples K` (default 2500), `--pulses P` (default 3),
//! `--runs R` (process-model runs, default 12), `--starts S` (default 200), `--draws D`
//! (noise draws per layout of the auto table, default 1), `--records E` (exact9, default 40),
//! `--only TABLE`,
//! `--out FILE`.

use anyhow::{Context, Result, bail};
use kinematics::{Layout, Motion, Vec3};
use rayon::prelude::*;
use recon::crb::CrbModel;
use recon::kalman::{Filter, KalmanOptions, Mat6, Model, PosteriorCrb, Prior, Smoother, Vec6};
use recon::{Estimator, Options, Output, PerSample};
use simgen::SensorNoise;

/// One pulse: its peak |Ω| and, per method, (peak error, mean squared error, reported 1-σ of
/// the peak: NaN for the per-sample solvers).
type PulseRow = (f64, Vec<Option<(f64, f64, f64)>>);

const SIZES: [usize; 6] = [7, 8, 9, 10, 12, 16];
const METHODS: [&str; 4] = ["smoother", "filter", "ml", "auto"];
const SIGMA: f64 = 0.01;

struct Config {
    layouts: usize,
    samples: usize,
    pulses: usize,
    runs: usize,
    starts: usize,
    draws: usize,
    records: usize,
    only: Option<String>,
    memory: Option<usize>,
    out: Option<String>,
}

fn parse(args: &[String]) -> Result<Config> {
    let mut c = Config {
        layouts: 3,
        samples: 2500,
        pulses: 3,
        runs: 12,
        starts: 200,
        draws: 1,
        records: 40,
        only: None,
        memory: None,
        out: None,
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = || it.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--layouts" => c.layouts = val()?.parse().context("--layouts")?,
            "--samples" => c.samples = val()?.parse().context("--samples")?,
            "--pulses" => c.pulses = val()?.parse().context("--pulses")?,
            "--runs" => c.runs = val()?.parse().context("--runs")?,
            "--starts" => c.starts = val()?.parse().context("--starts")?,
            "--draws" => c.draws = val()?.parse().context("--draws")?,
            "--records" => c.records = val()?.parse().context("--records")?,
            "--only" => c.only = Some(val()?.clone()),
            "--memory" => c.memory = Some(val()?.parse().context("--memory")?),
            "--out" => c.out = Some(val()?.clone()),
            _ => bail!(
                "unknown flag {a}; usage: cargo xtask report-filter [--layouts L] [--samples K] \
                 [--pulses P] [--runs R] [--starts S] [--draws D] [--records E] \
                 [--only smooth|impact|process|sign|auto|exact9|speed] \
                 [--memory K] [--out FILE]"
            ),
        }
    }
    if c.layouts < 1
        || c.samples < 100
        || c.pulses < 1
        || c.runs < 1
        || c.starts < 1
        || c.draws < 1
        || c.records < 2
    {
        bail!(
            "need --layouts ≥ 1, --samples ≥ 100, --pulses, --runs, --starts, --draws ≥ 1, \
             --records ≥ 2"
        );
    }
    Ok(c)
}

/// The smooth motion of the tables (`simgen::smooth_record`).
fn smooth(seed: u64, samples: usize) -> Vec<(f64, Motion)> {
    simgen::smooth_record(seed, samples)
}

fn noisy(layout: &Layout, rec: &[(f64, Motion)], seed: u64) -> Vec<Vec<f64>> {
    let ms: Vec<Motion> = rec.iter().map(|r| r.1).collect();
    simgen::sensor_outputs(layout, &ms, SensorNoise::Gaussian { sigma: SIGMA }, seed)
}

/// Runs `est` over the record; `None` when it fails.
fn drive(est: &mut dyn Estimator, rec: &[(f64, Motion)], ys: &[Vec<f64>]) -> Option<Vec<Output>> {
    let mut out = Vec::with_capacity(rec.len());
    for ((t, _), y) in rec.iter().zip(ys) {
        est.push(*t, y, &mut out).ok()?;
    }
    est.finish(&mut out).ok()?;
    (out.len() == rec.len()).then_some(out)
}

fn build(
    method: &str,
    layout: &Layout,
    rec: &[(f64, Motion)],
) -> Result<Box<dyn Estimator>, String> {
    let n = layout.len();
    match method {
        "smoother" => Smoother::new(layout, &KalmanOptions::default())
            .map(|s| Box::new(s) as Box<dyn Estimator>)
            .map_err(|e| e.to_string()),
        "filter" => Filter::new(layout, &KalmanOptions::default())
            .map(|s| Box::new(s) as Box<dyn Estimator>)
            .map_err(|e| e.to_string()),
        _ => {
            let o = Options::new()
                .with_initial_rate(Some(rec[0].1.ang_rate))
                .with_noise(Some(vec![SIGMA; n]));
            recon::build_solver(method, layout, &o)
                .map(|s| Box::new(PerSample::new(s)) as Box<dyn Estimator>)
                .map_err(|e| e.to_string())
        }
    }
}

fn cell(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => {
            if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e4) {
                format!("{x:.2e}")
            } else {
                format!("{x:.4}")
            }
        }
        Some(_) => "diverged".into(),
        None => "—".into(),
    }
}

fn smooth_table(c: &Config, md: &mut String) {
    md.push_str(&format!(
        "### Smooth motion (500 Hz, σ = {SIGMA} m/s², {} samples, {} layouts per N)\n\n\
         N ≥ 9: mean |ΔΩ|² / mean per-sample CRB (median of the per-layout ratios in \
         brackets); N < 9: RMS |ΔΩ| in rad/s. `smoother`, `filter`: no option given; `ml`, \
         `auto`: true initial rate and σ.\n\n| N | {} |\n|---|{}\n",
        c.samples,
        c.layouts,
        METHODS.join(" | "),
        "---|".repeat(METHODS.len())
    ));
    for &n in &SIZES {
        let rows: Vec<Vec<Option<(f64, f64)>>> = (0..c.layouts)
            .into_par_iter()
            .map(|l| {
                let seed = 1000 * n as u64 + l as u64;
                let layout = simgen::random_layout(n, 0.3, seed);
                let rec = smooth(seed, c.samples);
                let ys = noisy(&layout, &rec, seed);
                let crb = (n >= 9)
                    .then(|| CrbModel::uniform(&layout, SIGMA).ok())
                    .flatten();
                METHODS
                    .iter()
                    .map(|m| {
                        let mut est = build(m, &layout, &rec).ok()?;
                        let out = drive(est.as_mut(), &rec, &ys)?;
                        let (mut se, mut bound, mut k) = (0.0, 0.0, 0.0);
                        for (o, (_, t)) in out.iter().zip(&rec) {
                            let e2 = (o.motion.ang_rate - t.ang_rate).norm_squared();
                            let b = crb
                                .as_ref()
                                .map_or(1.0, |c| c.rate_bound(&t.ang_rate).powi(2));
                            if b.is_finite() {
                                se += if e2.is_finite() { e2 } else { f64::INFINITY };
                                bound += b;
                                k += 1.0;
                            }
                        }
                        Some((se / k, bound / k))
                    })
                    .collect()
            })
            .collect();
        let mut line = format!("| {n} |");
        for mi in 0..METHODS.len() {
            let per: Vec<(f64, f64)> = rows.iter().filter_map(|r| r[mi]).collect();
            if per.is_empty() && n < 9 && mi >= 2 {
                line.push_str(" — (needs N ≥ 9) |");
                continue;
            }
            if per.len() < rows.len() {
                line.push_str(&format!(
                    " failed on {} of {} |",
                    rows.len() - per.len(),
                    rows.len()
                ));
                continue;
            }
            let v = if n >= 9 {
                let mse: f64 = per.iter().map(|p| p.0).sum::<f64>() / per.len() as f64;
                let b: f64 = per.iter().map(|p| p.1).sum::<f64>() / per.len() as f64;
                let mut ratios: Vec<f64> = per.iter().map(|p| p.0 / p.1).collect();
                ratios.sort_by(f64::total_cmp);
                format!(
                    "{} ({})",
                    cell(Some(mse / b)),
                    cell(Some(ratios[ratios.len() / 2]))
                )
            } else {
                let mse: f64 = per.iter().map(|p| p.0).sum::<f64>() / per.len() as f64;
                let worst = per.iter().map(|p| p.0.sqrt()).fold(0.0, f64::max);
                format!("{} (worst {})", cell(Some(mse.sqrt())), cell(Some(worst)))
            };
            line.push_str(&format!(" {v} |"));
        }
        md.push_str(&line);
        md.push('\n');
        eprintln!("smooth N = {n} done");
    }
    md.push('\n');
}

fn impact_table(c: &Config, md: &mut String) {
    md.push_str(&format!(
        "### Impact pulses (`HeadImpact::random`, σ = {SIGMA} m/s², {} pulses per N)\n\n\
         Error of the peak |Ω| (rad/s, mean over pulses) / RMS |ΔΩ| (rad/s). `smoother`, \
         `filter`: no option; `ml`, `auto`: true initial rate (0) and σ. Last column: the \
         pulses on which the default (`smoother`) has a larger peak error than `ml`, and of \
         those the ones where the excess is more than twice the smoother's reported 1-σ of \
         |Ω| at its peak (the peak's own uncertainty).\n\n\
         | N | peak |Ω| | {} | smoother worse than ml |\n|---|---|{}---|\n",
        c.pulses,
        METHODS.join(" | "),
        "---|".repeat(METHODS.len())
    ));
    for &n in &SIZES {
        let rows: Vec<PulseRow> = (0..c.pulses)
            .into_par_iter()
            .map(|l| {
                let seed = 5000 + 100 * n as u64 + l as u64;
                let layout = simgen::random_layout(n, 0.1, seed);
                let hit = simgen::impact::HeadImpact::random(seed);
                let r = hit.generate().expect("valid impact");
                let rec: Vec<(f64, Motion)> = r.t.into_iter().zip(r.motion).collect();
                let ys = noisy(&layout, &rec, seed);
                let peak = rec.iter().map(|r| r.1.ang_rate.norm()).fold(0.0, f64::max);
                let per = METHODS
                    .iter()
                    .map(|m| {
                        let mut est = build(m, &layout, &rec).ok()?;
                        let out = drive(est.as_mut(), &rec, &ys)?;
                        let top = out
                            .iter()
                            .max_by(|a, b| {
                                a.motion
                                    .ang_rate
                                    .norm()
                                    .total_cmp(&b.motion.ang_rate.norm())
                            })
                            .expect("a record");
                        let p = top.motion.ang_rate.norm();
                        // The reported 1-σ of |Ω| at the peak (the smoother's and filter's
                        // diagnostic columns; correlations between components neglected).
                        let u = top.motion.ang_rate / p.max(f64::MIN_POSITIVE);
                        let sd = match top.diag.get(..3) {
                            Some(d) => (0..3).map(|i| (u[i] * d[i]).powi(2)).sum::<f64>().sqrt(),
                            None => f64::NAN,
                        };
                        let mse = out
                            .iter()
                            .zip(&rec)
                            .map(|(o, (_, t))| (o.motion.ang_rate - t.ang_rate).norm_squared())
                            .sum::<f64>()
                            / out.len() as f64;
                        Some(((p - peak).abs(), mse, sd))
                    })
                    .collect();
                (peak, per)
            })
            .collect();
        let peak = rows.iter().map(|r| r.0).sum::<f64>() / rows.len() as f64;
        let mut line = format!("| {n} | {peak:.1} |");
        for mi in 0..METHODS.len() {
            let per: Vec<(f64, f64, f64)> = rows.iter().filter_map(|r| r.1[mi]).collect();
            if per.len() < rows.len() {
                line.push_str(" — |");
                continue;
            }
            let pe = per.iter().map(|p| p.0).sum::<f64>() / per.len() as f64;
            let rms = (per.iter().map(|p| p.1).sum::<f64>() / per.len() as f64).sqrt();
            line.push_str(&format!(" {} / {} |", cell(Some(pe)), cell(Some(rms))));
        }
        // Per pulse: the smoother (METHODS[0]) against ml (METHODS[2]).
        let pairs: Vec<(f64, f64, f64)> = rows
            .iter()
            .filter_map(|r| Some((r.1[0]?.0, r.1[2]?.0, r.1[0]?.2)))
            .collect();
        for (l, r) in rows.iter().enumerate() {
            if let (Some(s), Some(m)) = (r.1[0], r.1[2])
                && s.0 > m.0
            {
                eprintln!(
                    "impact N = {n}, seed {}: peak error smoother {:.3e} > ml {:.3e} rad/s \
                     (smoother's 1-σ at its peak {:.3e}; RMS {:.3e} / {:.3e})",
                    5000 + 100 * n as u64 + l as u64,
                    s.0,
                    m.0,
                    s.2,
                    s.1.sqrt(),
                    m.1.sqrt()
                );
            }
        }
        if pairs.is_empty() {
            line.push_str(" — |");
        } else {
            let worse = pairs.iter().filter(|(s, m, _)| s > m).count();
            let beyond = pairs
                .iter()
                .filter(|(s, m, sd)| (s - m).is_nan() || sd.is_nan() || s - m > 2.0 * sd)
                .count();
            line.push_str(&format!(
                " {worse} of {} ({beyond} by more than twice its 1-σ) |",
                pairs.len()
            ));
        }
        md.push_str(&line);
        md.push('\n');
        eprintln!("impact N = {n} done");
    }
    md.push('\n');
}

fn process_table(c: &Config, md: &mut String) {
    md.push_str(&format!(
        "### Motions drawn from the process model ({} runs × 400 samples per N, q = 1e3 \
         rad²/s⁵, σ = {SIGMA} m/s², first 50 samples left out)\n\n\
         | N | filter MSE / PCRB | filter mean NEES(Ω) | smoother MSE / PCRB | filter, q from the \
         data: MSE / PCRB |\n|---|---|---|---|---|\n",
        c.runs
    ));
    let (q, dt) = (1e3, 2e-3);
    let mean = Vec6::new(2.0, -1.0, 3.0, 0.0, 0.0, 0.0);
    let mut cov = Mat6::zeros();
    for i in 0..3 {
        cov[(i, i)] = 0.05f64.powi(2);
        cov[(i + 3, i + 3)] = 25.0;
    }
    for n in [9usize, 10, 12] {
        let layout = simgen::random_layout(n, 0.3, 31 + n as u64);
        let model = Model::new(&layout, Some(&vec![SIGMA; n])).expect("layout");
        let per: Vec<[f64; 5]> = (0..c.runs)
            .into_par_iter()
            .map(|k| {
                let p = simgen::process::JerkProcess {
                    q,
                    dt,
                    samples: 400,
                    mean_rate: Vec3::new(2.0, -1.0, 3.0),
                    mean_accel: Vec3::zeros(),
                    sd_rate: 0.05,
                    sd_accel: 5.0,
                    seed: 50 + k as u64,
                };
                let r = simgen::process::jerk_process(&p).expect("valid");
                let rec: Vec<(f64, Motion)> = r.t.into_iter().zip(r.motion).collect();
                let ys = noisy(&layout, &rec, 90 + k as u64);
                let given = KalmanOptions {
                    noise: Some(vec![SIGMA; n]),
                    jerk: Some(q),
                    prior: Some(Prior { mean, cov }),
                    ..KalmanOptions::default()
                };
                let auto_q = KalmanOptions {
                    jerk: None,
                    ..given.clone()
                };
                let f = drive(&mut Filter::new(&layout, &given).expect("ok"), &rec, &ys);
                let s = drive(&mut Smoother::new(&layout, &given).expect("ok"), &rec, &ys);
                let fa = drive(&mut Filter::new(&layout, &auto_q).expect("ok"), &rec, &ys);
                let mut crb = PosteriorCrb::new(&cov, q, dt);
                let mut acc = [0.0; 5];
                for (i, (_, m)) in rec.iter().enumerate() {
                    crb.advance(
                        if i == 0 { 0.0 } else { dt },
                        &model.information(&m.ang_rate),
                    );
                    if i < 50 {
                        continue;
                    }
                    acc[0] += crb.rate_mse();
                    let e = |o: &Option<Vec<Output>>| {
                        o.as_ref().map_or(f64::INFINITY, |o| {
                            (o[i].motion.ang_rate - m.ang_rate).norm_squared()
                        })
                    };
                    acc[1] += e(&f);
                    if let Some(fo) = &f {
                        let d = fo[i].motion.ang_rate - m.ang_rate;
                        acc[2] += (0..3).map(|j| (d[j] / fo[i].diag[j]).powi(2)).sum::<f64>();
                    }
                    acc[3] += e(&s);
                    acc[4] += e(&fa);
                }
                acc
            })
            .collect();
        let sum = per.iter().fold([0.0; 5], |mut a, p| {
            for i in 0..5 {
                a[i] += p[i];
            }
            a
        });
        let count = (c.runs * 350) as f64;
        md.push_str(&format!(
            "| {n} | {} | {} | {} | {} |\n",
            cell(Some(sum[1] / sum[0])),
            cell(Some(sum[2] / count)),
            cell(Some(sum[3] / sum[0])),
            cell(Some(sum[4] / sum[0]))
        ));
        eprintln!("process N = {n} done");
    }
    md.push('\n');
}

fn sign_table(c: &Config, md: &mut String) {
    md.push_str(&format!(
        "### Sign without an initial rate ({} random starts per N; smoother, no option, σ = \
         {SIGMA} m/s², 1000 samples)\n\n| N | right sign | failed runs | seeds of the wrong signs |\n|---|---|---|---|\n",
        c.starts
    ));
    for n in [9usize, 10, 12, 16, 7, 8] {
        let res: Vec<Option<bool>> = (0..c.starts)
            .into_par_iter()
            .map(|k| {
                let seed = 20_000 + 1000 * n as u64 + k as u64;
                let layout = simgen::random_layout(n, 0.3, seed);
                let rec = smooth(seed, 1000);
                let ys = noisy(&layout, &rec, seed);
                let mut s = Smoother::new(&layout, &KalmanOptions::default()).ok()?;
                let out = drive(&mut s, &rec, &ys)?;
                let mid = rec.len() / 2;
                let (e, w) = (out[mid].motion.ang_rate, rec[mid].1.ang_rate);
                Some((e - w).norm() < (e + w).norm())
            })
            .collect();
        let right = res.iter().filter(|r| **r == Some(true)).count();
        let failed = res.iter().filter(|r| r.is_none()).count();
        let wrong: Vec<String> = (0..c.starts)
            .filter(|&k| res[k] == Some(false))
            .map(|k| (20_000 + 1000 * n as u64 + k as u64).to_string())
            .collect();
        md.push_str(&format!(
            "| {n} | {right} of {} ({:.1} %) | {failed} | {} |\n",
            c.starts,
            100.0 * right as f64 / c.starts as f64,
            if wrong.is_empty() {
                "—".to_string()
            } else {
                wrong.join(", ")
            }
        ));
        eprintln!("sign N = {n} done");
    }
    md.push('\n');
}

fn auto_table(c: &Config, md: &mut String) {
    let n = 10usize;
    let spread = c.draws > 1;
    md.push_str(&format!(
        "### `auto` at N = {n} against the per-sample CRB (σ = {SIGMA} m/s², {} samples{}, the \
         layouts and motions of the smooth table, true initial rate and σ given)\n\n\
         | layout | mean |ΔΩ|² / mean CRB |{} samples with |ΔΩ|² > 10× CRB | ≤ 1.1 | ML from the \
         true Ω: mean |ΔΩ|² / mean CRB |{} samples off that minimum | second-order Bhattacharyya \
         bound / CRB | second-order ML MSE / CRB | second-order bias-corrected ML / CRB |\n\
         |---|---|{}---|---|---|{}---|---|---|---|\n",
        c.samples,
        if spread {
            format!(" × {} noise draws, pooled", c.draws)
        } else {
            String::new()
        },
        if spread {
            " single draws (min–max) |"
        } else {
            ""
        },
        if spread {
            " that ML's squared bias / scatter (× mean CRB) |"
        } else {
            ""
        },
        if spread { "---|" } else { "" },
        if spread { "---|" } else { "" },
    ));
    // Per draw: (Σ|ΔΩ|², Σ|ΔΩ_ML|², ΣCRB, samples, far, off, Σ second-order Bhattacharyya
    // bound, Σ second-order ML MSE, Σ second-order bias-corrected ML MSE: the last three on the
    // first draw only, as they depend on the truth alone).
    type Sums = (f64, f64, f64, f64, f64, f64, f64, f64, f64);
    let jobs: Vec<(usize, usize)> = (0..c.layouts)
        .flat_map(|l| (0..c.draws).map(move |d| (l, d)))
        .collect();
    // With the ML's error at each sample (NaN where the bound is infinite), for its bias, and
    // on the first draw the CRB and the second-order ML and bias-corrected MSE of each sample,
    // and the error of that ML corrected by its second-order bias at the estimate.
    type Job = (Sums, Vec<Vec3>, Vec<[f64; 3]>, Vec<Vec3>);
    let sums: Vec<Option<Job>> = jobs
        .into_par_iter()
        .map(|(l, d)| {
            let seed = 1000 * n as u64 + l as u64;
            let layout = simgen::random_layout(n, 0.3, seed);
            let rec = smooth(seed, c.samples);
            // The first draw is the smooth table's noise; the others are further streams.
            let ys = noisy(&layout, &rec, seed + 1_000_003 * d as u64);
            let crb = CrbModel::uniform(&layout, SIGMA).ok()?;
            let mut est = build("auto", &layout, &rec).ok()?;
            let out = drive(est.as_mut(), &rec, &ys)?;
            let proj = recon::Projection::new(&layout, Some(&vec![SIGMA; n])).ok()?;
            let ropts = recon::ml::RefineOptions::default();
            let mut s: Sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            let mut errs = Vec::with_capacity(rec.len());
            let mut preds = Vec::with_capacity(if d == 0 { rec.len() } else { 0 });
            let mut corrected = Vec::with_capacity(rec.len());
            for ((o, (_, t)), y) in out.iter().zip(&rec).zip(&ys) {
                let e2 = (o.motion.ang_rate - t.ang_rate).norm_squared();
                let b = crb.rate_bound(&t.ang_rate).powi(2);
                if d == 0 && b.is_finite() {
                    s.6 += crb.bhattacharyya_rate_mse(&t.ang_rate);
                    let (ml, corrected) = crb
                        .second_order_rate(&t.ang_rate)
                        .map_or((f64::INFINITY, f64::INFINITY), |so| {
                            (so.ml_mse(), so.corrected_mse())
                        });
                    s.7 += ml;
                    s.8 += corrected;
                    preds.push([b, ml, corrected]);
                } else if d == 0 {
                    preds.push([f64::NAN; 3]);
                }
                let ml = recon::ml::refine(&proj, y, t.ang_rate, &ropts)
                    .ok()?
                    .motion
                    .ang_rate;
                errs.push(if b.is_finite() {
                    ml - t.ang_rate
                } else {
                    Vec3::repeat(f64::NAN)
                });
                // Ω̂ − b(Ω̂) where the expansion holds at the estimate (plugged in everywhere,
                // the correction has tails of 1e19× the bound: Ω̂ near a singular direction);
                // Ω̂ elsewhere.
                let bc = match crb.second_order_rate(&ml) {
                    Ok(so) if (so.ml_mse() / so.crb_mse() - 1.0).abs() <= HOLDS => ml - so.bias,
                    _ => ml,
                };
                corrected.push(bc - t.ang_rate);
                if b.is_finite() {
                    s.0 += if e2.is_finite() { e2 } else { f64::INFINITY };
                    s.1 += (ml - t.ang_rate).norm_squared();
                    s.2 += b;
                    s.3 += 1.0;
                    if e2.is_nan() || e2 > 10.0 * b {
                        s.4 += 1.0;
                    }
                    let dd = (o.motion.ang_rate - ml).norm();
                    if dd.is_nan() || dd > 1e-6 * t.ang_rate.norm().max(1.0) {
                        s.5 += 1.0;
                    }
                }
            }
            Some((s, errs, preds, corrected))
        })
        .collect();
    let mut met = 0;
    let mut valid = Vec::new();
    for (l, per) in sums.chunks(c.draws).enumerate() {
        let Some(per) = per.iter().cloned().collect::<Option<Vec<Job>>>() else {
            md.push_str(&format!(
                "| {l} | failed |{} — | no | — |{} — | — | — | — |\n",
                if spread { " — |" } else { "" },
                if spread { " — |" } else { "" }
            ));
            continue;
        };
        let preds = per[0].2.clone();
        let corrected: Vec<Vec<Vec3>> = per.iter().map(|j| j.3.clone()).collect();
        let (per, errs): (Vec<Sums>, Vec<Vec<Vec3>>) =
            per.into_iter().map(|(s, e, _, _)| (s, e)).unzip();
        if spread {
            valid.push((l, where_expansion_holds(&preds, &errs, &corrected)));
        }
        let tot = per.iter().fold((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), |a, s| {
            (
                a.0 + s.0,
                a.1 + s.1,
                a.2 + s.2,
                a.3 + s.3,
                a.4 + s.4,
                a.5 + s.5,
            )
        });
        let ratio = tot.0 / tot.2;
        let ok = ratio <= 1.1;
        met += usize::from(ok);
        let range = if spread {
            let r: Vec<f64> = per.iter().map(|s| s.0 / s.2).collect();
            let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            format!(" {}–{} |", cell(Some(lo)), cell(Some(hi)))
        } else {
            String::new()
        };
        // The ML's squared bias, unbiased from the D draws of each sample: D|ē|² − s², s² the
        // sample variance over the draws; the scatter is the rest of its squared error.
        let split = if spread {
            let dn = c.draws as f64;
            let mut bias = 0.0;
            for k in 0..errs[0].len() {
                if !errs[0][k].x.is_finite() {
                    continue;
                }
                let mean = errs.iter().fold(Vec3::zeros(), |a, e| a + e[k]) / dn;
                let s2 = errs
                    .iter()
                    .map(|e| (e[k] - mean).norm_squared())
                    .sum::<f64>()
                    / (dn - 1.0);
                bias += dn * mean.norm_squared() - s2;
            }
            format!(
                " {} / {} |",
                cell(Some(bias / tot.2)),
                cell(Some((tot.1 - bias) / tot.2))
            )
        } else {
            String::new()
        };
        md.push_str(&format!(
            "| {l} | {} |{range} {:.2} % | {} | {} |{split} {:.2} % | {} | {} | {} |\n",
            cell(Some(ratio)),
            100.0 * tot.4 / tot.3,
            if ok { "yes" } else { "no" },
            cell(Some(tot.1 / tot.2)),
            100.0 * tot.5 / tot.3,
            cell(Some(per[0].6 / per[0].2)),
            cell(Some(per[0].7 / per[0].2)),
            cell(Some(per[0].8 / per[0].2))
        ));
    }
    md.push_str(&format!(
        "\n{met} of {} layouts within 1.1× the bound.\n\n",
        c.layouts
    ));
    if spread {
        md.push_str(&format!(
            "The second-order columns on the samples where the expansion holds (predicted ML \
             excess over the CRB at most {HOLDS} of it), against the truth-started ML there \
             and that ML corrected by its second-order bias at the estimate (Ω̂ − b(Ω̂), where \
             the expansion holds at Ω̂; Ω̂ elsewhere), each \
             its mean squared error over the {} draws; last column: the corrected ML measured on \
             all samples:\n\n\
             | layout | share of the summed CRB | ML: measured / CRB | ML: second order / CRB | \
             bias-corrected ML: measured / CRB | bias-corrected ML: second order / CRB | \
             bias-corrected ML, all samples: measured / CRB |\n|---|---|---|---|---|---|---|\n",
            c.draws
        ));
        for (l, [share, measured, ml, bc_measured, bc, bc_all]) in valid {
            md.push_str(&format!(
                "| {l} | {:.1} % | {} | {} | {} | {} | {} |\n",
                100.0 * share,
                cell(Some(measured)),
                cell(Some(ml)),
                cell(Some(bc_measured)),
                cell(Some(bc)),
                cell(Some(bc_all))
            ));
        }
        md.push('\n');
    }
    eprintln!("auto N = {n} done");
    auto_random_records(c, md);
}

/// The predicted relative excess of the ML over the CRB up to which the second-order expansion
/// is taken to hold on a sample (beyond it the next order need not be small).
const HOLDS: f64 = 0.05;

/// On the samples where the second-order expansion holds (`preds`: CRB, second-order ML and
/// bias-corrected MSE per sample, NaN where the bound is infinite; `errs`: the truth-started
/// ML's error per draw and sample; `corrected`: the same corrected by its bias): their share of
/// the summed CRB, the measured ML MSE (mean over the draws), the second-order ML MSE, the
/// measured and the second-order bias-corrected MSE, each summed over them over their summed
/// CRB; and the measured bias-corrected MSE over all samples over the summed CRB.
fn where_expansion_holds(
    preds: &[[f64; 3]],
    errs: &[Vec<Vec3>],
    corrected: &[Vec<Vec3>],
) -> [f64; 6] {
    let mse = |e: &[Vec<Vec3>], k: usize| {
        e.iter().map(|e| e[k].norm_squared()).sum::<f64>() / e.len() as f64
    };
    let (mut all, mut crb, mut measured, mut ml) = (0.0, 0.0, 0.0, 0.0);
    let (mut bc_measured, mut bc, mut bc_all) = (0.0, 0.0, 0.0);
    for (k, &[b, m, c]) in preds.iter().enumerate() {
        if !b.is_finite() {
            continue;
        }
        all += b;
        bc_all += mse(corrected, k);
        if (m / b - 1.0).abs() <= HOLDS {
            crb += b;
            ml += m;
            bc += c;
            measured += mse(errs, k);
            bc_measured += mse(corrected, k);
        }
    }
    [
        crb / all,
        measured / crb,
        ml / crb,
        bc_measured / crb,
        bc / crb,
        bc_all / all,
    ]
}

/// `auto` at N = 10 on `--starts` random (layout, motion, noise) records of 1000 samples
/// against the per-sample minimum of the true basin (the refinement started from the true
/// `Ω`): how many break the bounds of the N = 11, 12 property test of `recon::auto` (squared
/// error above 1.2× the true basin's, or more than 20 samples elsewhere), and how many by far
/// (above 10×).
fn auto_random_records(c: &Config, md: &mut String) {
    let n = 10usize;
    let samples = 1000;
    let res: Vec<Option<(f64, usize)>> = (0..c.starts)
        .into_par_iter()
        .map(|k| {
            let seed = 30_000 + k as u64;
            let layout = simgen::random_layout(n, 0.3, seed);
            let rec = smooth(seed + 500_000, samples);
            let ys = noisy(&layout, &rec, seed);
            let mut est = build("auto", &layout, &rec).ok()?;
            let out = drive(est.as_mut(), &rec, &ys)?;
            let proj = recon::Projection::new(&layout, Some(&vec![SIGMA; n])).ok()?;
            let ropts = recon::ml::RefineOptions::default();
            let (mut se, mut so, mut off) = (0.0, 0.0, 0usize);
            for ((o, (_, t)), y) in out.iter().zip(&rec).zip(&ys) {
                let ml = recon::ml::refine(&proj, y, t.ang_rate, &ropts)
                    .ok()?
                    .motion
                    .ang_rate;
                se += (o.motion.ang_rate - t.ang_rate).norm_squared();
                so += (ml - t.ang_rate).norm_squared();
                if (o.motion.ang_rate - ml).norm() > 1e-6 * t.ang_rate.norm().max(1.0) {
                    off += 1;
                }
            }
            Some((se / so, off))
        })
        .collect();
    let failed = res.iter().filter(|r| r.is_none()).count();
    let broke: Vec<(usize, f64, usize)> = res
        .iter()
        .enumerate()
        .filter_map(|(k, r)| r.map(|(q, off)| (k, q, off)))
        .filter(|&(_, q, off)| q.is_nan() || q > 1.2 || off > 20)
        .collect();
    let far = broke.iter().filter(|b| b.1.is_nan() || b.1 > 10.0).count();
    let list: Vec<String> = broke
        .iter()
        .map(|(k, q, off)| format!("{} ({q:.3}×, {off} samples)", 30_000 + k))
        .collect();
    md.push_str(&format!(
        "`auto` at N = {n} on {} random records ({samples} samples, σ = {SIGMA} m/s², true \
         initial rate and σ; layout seed 30000 + k, motion seed 530000 + k): {} break a bound \
         of the N = 11, 12 property test (squared error above 1.2× the true basin's minimum, or \
         more than 20 samples elsewhere), {far} of them above 10×; {failed} failed to run.{}\n\n",
        c.starts,
        broke.len(),
        if list.is_empty() {
            String::new()
        } else {
            format!(" Layout seeds: {}.", list.join(", "))
        }
    ));
    eprintln!("auto N = {n}, random records done");
}

/// CPU seconds used by this process so far (user + system, from /proc/self/stat).
/// The paper's motion (600 samples at `dt`) on nine-sensor layouts `random_layout(9, 0.3,
/// 1000 + k)`, `k` < `records`, from rest for even `k` and from a rate drawn uniformly in
/// `(−1, 1)³` (`ChaCha8Rng` of seed `k`) for odd `k`, with noise `sigma` (seed `k`): the
/// samples whose `Ω` or `Ω̇` is more than 1e-6 of max(|value|, 1) off, in how many records, the
/// mean `|ΔΩ|²`, and the records the likelihood took as noise-free (module `recon::kalman`'s
/// vanishing-noise test), for the default smoother or the filter, with or without the
/// initial rate.
fn exact9_row(records: usize, dt: f64, sigma: f64, filter: bool, given: bool) -> String {
    use rand::{RngExt, SeedableRng};
    let res: Vec<Option<(usize, f64, bool)>> = (0..records)
        .into_par_iter()
        .map(|k| {
            let k = k as u64;
            let layout = simgen::random_layout(9, 0.3, 1000 + k);
            let w0 = if k.is_multiple_of(2) {
                Vec3::zeros()
            } else {
                let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(k);
                Vec3::new(
                    r.random_range(-1.0..1.0),
                    r.random_range(-1.0..1.0),
                    r.random_range(-1.0..1.0),
                )
            };
            let opts = simgen::MotionOptions {
                samples: 600,
                dt,
                initial_rate: w0,
                ..simgen::MotionOptions::paper()
            };
            let m = simgen::generate_motion(&simgen::MotionProfile::paper(), &opts).ok()?;
            let rec: Vec<(f64, Motion)> = m.t.into_iter().zip(m.motion).collect();
            let ms: Vec<Motion> = rec.iter().map(|r| r.1).collect();
            let noise = if sigma > 0.0 {
                SensorNoise::Gaussian { sigma }
            } else {
                SensorNoise::None
            };
            let ys = simgen::sensor_outputs(&layout, &ms, noise, k);
            let ko = KalmanOptions {
                initial_rate: given.then_some(w0),
                ..KalmanOptions::default()
            };
            let mut est: Box<dyn Estimator> = if filter {
                Box::new(Filter::new(&layout, &ko).ok()?)
            } else {
                Box::new(Smoother::new(&layout, &ko).ok()?)
            };
            let out = drive(est.as_mut(), &rec, &ys)?;
            let mut off = 0;
            let mut se = 0.0;
            for (o, (_, m)) in out.iter().zip(&rec) {
                let ew = (o.motion.ang_rate - m.ang_rate).norm() / m.ang_rate.norm().max(1.0);
                let eb = (o.motion.ang_accel - m.ang_accel).norm() / m.ang_accel.norm().max(1.0);
                se += (o.motion.ang_rate - m.ang_rate).norm_squared();
                if ew >= 1e-6 || eb >= 1e-6 {
                    off += 1;
                }
            }
            let decided = est
                .report()
                .iter()
                .any(|l| l.contains("taken as noise-free"));
            Some((off, se / rec.len() as f64, decided))
        })
        .collect();
    let ok: Vec<&(usize, f64, bool)> = res.iter().flatten().collect();
    let off: usize = ok.iter().map(|r| r.0).sum();
    let recs = ok.iter().filter(|r| r.0 > 0).count();
    let mse = ok.iter().map(|r| r.1).sum::<f64>() / ok.len().max(1) as f64;
    let decided = ok.iter().filter(|r| r.2).count();
    format!(
        "| {dt} s | {} | {} | {} | {off} in {recs} | {mse:.4e} | {decided} | {} |\n",
        if sigma > 0.0 {
            format!("{sigma:e}")
        } else {
            "0".into()
        },
        if filter { "filter" } else { "smoother" },
        if given { "yes" } else { "no" },
        records - ok.len()
    )
}

/// The `exact9` table (docs/filtering.md, "What is still not exact"): nine sensors on the
/// paper's motion, exact and noisy.
fn exact9_table(c: &Config, md: &mut String) {
    let r = c.records;
    md.push_str(&format!(
        "### Nine sensors on the paper's motion ({r} records of 600 samples for exact outputs, \
         {} for noisy ones)\n\n| step | σ (m/s²) | estimator | initial rate given | samples off \
         (records) | mean \\|ΔΩ\\|² (rad²/s²) | taken as noise-free by the likelihood | failed \
         runs |\n|---|---|---|---|---|---|---|---|\n",
        r.div_ceil(2)
    ));
    for (dt, filter, given) in [
        (1.0, false, false),
        (1.0, false, true),
        (1.0, true, true),
        (0.1, false, true),
        (0.01, false, true),
    ] {
        md.push_str(&exact9_row(r, dt, 0.0, filter, given));
    }
    for sigma in [1e-2, 1e-3, 1e-4] {
        for dt in [1.0, 0.1, 0.01] {
            md.push_str(&exact9_row(r.div_ceil(2), dt, sigma, false, true));
        }
    }
    md.push('\n');
    eprintln!("exact9 done");
}

fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let tick = 100.0; // USER_HZ on Linux
    let u: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN);
    let s: f64 = f.get(12).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN);
    (u + s) / tick
}

fn speed_table(md: &mut String) {
    let samples = 200_000;
    let layout = simgen::random_layout(12, 0.3, 11);
    let rec = smooth(77, samples);
    let ys = noisy(&layout, &rec, 5);
    let given = KalmanOptions {
        initial_rate: Some(rec[0].1.ang_rate),
        noise: Some(vec![SIGMA; 12]),
        jerk: Some(10.0),
        prior: None,
        serial: false,
    };
    md.push_str(&format!(
        "### Speed (N = 12, {samples} samples, one thread, CPU time of this process)\n\n\
         | estimator | options | CPU s | samples/s |\n|---|---|---|---|\n"
    ));
    for (label, o) in [
        ("q, σ, Ω₀ given", &given),
        ("nothing given", &KalmanOptions::default()),
    ] {
        for name in ["filter", "smoother"] {
            let c0 = cpu_seconds();
            let mut est: Box<dyn Estimator> = if name == "filter" {
                Box::new(Filter::new(&layout, o).expect("ok"))
            } else {
                Box::new(Smoother::new(&layout, o).expect("ok"))
            };
            let out = drive(est.as_mut(), &rec, &ys);
            let c1 = cpu_seconds();
            assert!(out.is_some());
            md.push_str(&format!(
                "| {name} | {label} | {:.2} | {:.3e} |\n",
                c1 - c0,
                samples as f64 / (c1 - c0)
            ));
        }
    }
    md.push('\n');
}

fn memory(k: usize) -> Result<()> {
    let layout = simgen::random_layout(12, 0.3, 11);
    let mut s = Smoother::new(&layout, &KalmanOptions::default())?;
    let mut out = Vec::new();
    let dt = 0.002;
    let mut y = vec![0.0; 12];
    let mut r = simgen::rng(3, simgen::Stream::SensorNoise);
    use rand_distr::Distribution;
    let normal = rand_distr::Normal::new(0.0, SIGMA).expect("valid");
    for i in 0..k {
        let t = i as f64 * dt;
        let w = Vec3::new(2.0 + (0.7 * t).sin(), -1.0 + 0.5 * (1.3 * t).cos(), 3.0);
        let b = Vec3::new(0.7 * (0.7 * t).cos(), -0.65 * (1.3 * t).sin(), 0.0);
        let m = Motion::new(Vec3::new(0.0, 0.0, 9.81), b, w);
        layout.outputs_into(&m, &mut y);
        y.iter_mut().for_each(|v| *v += normal.sample(&mut r));
        s.push(t, &y, &mut out)?;
        out.clear();
    }
    let mut count = 0usize;
    let mut worst = 0.0f64;
    s.finish_with(&mut |chunk| {
        for o in chunk {
            let t = o.t;
            let w = Vec3::new(2.0 + (0.7 * t).sin(), -1.0 + 0.5 * (1.3 * t).cos(), 3.0);
            worst = worst.max((o.motion.ang_rate - w).norm());
        }
        count += chunk.len();
        Ok(())
    })?;
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let hwm = status
        .lines()
        .find(|l| l.starts_with("VmHWM"))
        .unwrap_or("VmHWM: ?");
    println!(
        "smoother over {count} samples (N = 12): peak resident memory {hwm}; largest |ΔΩ| {worst:.3e} rad/s"
    );
    for l in s.report() {
        println!("  {l}");
    }
    Ok(())
}

/// Runs the report.
pub fn run(args: &[String]) -> Result<()> {
    let c = parse(args)?;
    if let Some(k) = c.memory {
        return memory(k);
    }
    let want = |t: &str| c.only.as_deref().is_none_or(|o| o == t);
    let mut md = String::new();
    if want("smooth") {
        smooth_table(&c, &mut md);
    }
    if want("impact") {
        impact_table(&c, &mut md);
    }
    if want("process") {
        process_table(&c, &mut md);
    }
    if want("sign") {
        sign_table(&c, &mut md);
    }
    if want("auto") {
        auto_table(&c, &mut md);
    }
    if want("exact9") {
        exact9_table(&c, &mut md);
    }
    if want("speed") {
        speed_table(&mut md);
    }
    print!("{md}");
    if let Some(path) = &c.out {
        std::fs::write(path, &md).with_context(|| format!("cannot write {path}"))?;
    }
    Ok(())
}
