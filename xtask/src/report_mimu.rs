//! `cargo xtask report-mimu [--data FILE]`: the step-by-step table of docs/real-data.md on a
//! MIMU4444BT recording (default: the in-repo excerpt `crates/arrays/tests/data/
//! exp_1_excerpt.bin`; the full `exp_1.bin` with `--data`), a thin call of crate `arrays` —
//! the same library calls as `gyrofree import mimu4444bt`, `calibrate-array` and `evaluate`.
//!
//! Split: the dynamic phase is where the gyro rate first and last exceeds 10 rad/s (±1 s);
//! calibration on everything before the middle of it (the static poses and the first half of
//! the motion), evaluation on the rest after a 1-s gap, `|Ω| > 5 rad/s`, saturated samples
//! excluded.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use arrays::calibrate::{CalibrateOptions, calibrate_array};
use arrays::estimator::{RecordOptions, Timing, reconstruct_record};
use arrays::evaluate::{EvalOptions, evaluate};
use kinematics::Vec3;

const USAGE: &str = "usage: cargo xtask report-mimu [--data FILE] [--estimator NAME] \
                     [--smoothed] [--clock-study] [--perturb] [--gap-study] [--selfcal]";

struct Args {
    data: PathBuf,
    opts: RecordOptions,
    clock_study: bool,
    perturb: bool,
    gap_study: bool,
    selfcal: bool,
}

fn parse(args: &[String]) -> Result<Args> {
    let mut data = crate::root().join("crates/arrays/tests/data/exp_1_excerpt.bin");
    let mut opts = RecordOptions::default();
    let mut clock_study = false;
    let mut perturb = false;
    let mut gap_study = false;
    let mut selfcal = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--data" => data = PathBuf::from(it.next().context("--data needs a value")?),
            "--estimator" => {
                opts.estimator = Some(it.next().context("--estimator needs a name")?.clone())
            }
            "--smoothed" => opts.smoothed = true,
            "--clock-study" => clock_study = true,
            "--perturb" => perturb = true,
            "--gap-study" => gap_study = true,
            "--selfcal" => selfcal = true,
            _ => bail!(USAGE),
        }
    }
    Ok(Args {
        data,
        opts,
        clock_study,
        perturb,
        gap_study,
        selfcal,
    })
}

/// Per-sample, per-IMU offsets from the gyroscopes, the older derivation (kept for
/// `--clock-study` and as the "current" row of `--gap-study`): each gyro's residual after an
/// affine fit to the mean of the eight, projected on `Ω̇` from central differences of the
/// 62.5-Hz mean gyro; samples with `|Ω̇| < 300 rad/s²` get no offset. Relative to the mean of
/// the IMUs. [`gyro_offsets_with`] projects on the accelerometers' `Ω̇` instead (the table's).
fn gyro_offsets(rec: &arrays::mimu::MimuRecording, t: &[f64]) -> Vec<Vec<f64>> {
    let n = rec.packets;
    let units = arrays::mimu::IMUS;
    let mean: Vec<Vec3> = (0..n).map(|i| rec.mean_gyro(i)).collect();
    let rate = |i: usize| {
        if i == 0 || i + 1 >= n {
            Vec3::zeros()
        } else {
            (mean[i + 1] - mean[i - 1]) / (t[i + 1] - t[i - 1])
        }
    };
    let idx: Vec<usize> = (0..n).filter(|&i| rate(i).norm() > 300.0).collect();
    let mut table = vec![vec![0.0; units]; n];
    for k in 0..units {
        let mut ata = nalgebra::Matrix4::<f64>::zeros();
        let mut atb = nalgebra::Matrix4x3::<f64>::zeros();
        for &i in &idx {
            let x = nalgebra::Vector4::new(mean[i].x, mean[i].y, mean[i].z, 1.0);
            ata += x * x.transpose();
            atb += x * rec.gyro[i][k].transpose();
        }
        let Some(inv) = ata.try_inverse() else {
            return table;
        };
        let fit = inv * atb;
        for &i in &idx {
            let x = nalgebra::Vector4::new(mean[i].x, mean[i].y, mean[i].z, 1.0);
            let e = rec.gyro[i][k] - fit.transpose() * x;
            let d = rate(i);
            table[i][k] = e.dot(&d) / d.norm_squared();
        }
    }
    for row in &mut table {
        let m = row.iter().sum::<f64>() / units as f64;
        row.iter_mut().for_each(|v| *v -= m);
    }
    table
}

/// Runs the report.
pub fn run(args: &[String]) -> Result<()> {
    let Args {
        data: path,
        opts,
        clock_study: study,
        perturb,
        gap_study: gap,
        selfcal,
    } = parse(args)?;
    let rec = arrays::mimu::read_mimu4444bt(&path)?;
    let mut imp = arrays::import::from_mimu(&rec)?;
    if perturb {
        // Rounding-sized changes of the input (1e-12 relative, a fixed pseudo-random pattern):
        // only the clocks are estimated and printed, to compare with a run without.
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        for row in &mut imp.rows {
            for v in row.iter_mut() {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1);
                let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                *v *= 1.0 + 2e-12 * u;
            }
        }
    }
    let reference = imp
        .reference
        .as_ref()
        .context("the import has a reference")?;
    let t = &imp.t;
    let fast: Vec<usize> = (0..t.len())
        .filter(|&i| reference.rate[i].norm() > 10.0)
        .collect();
    let (Some(&first), Some(&last)) = (fast.first(), fast.last()) else {
        bail!("no dynamic phase (|Ω| never exceeds 10 rad/s)");
    };
    let (d0, d1) = (t[first] - 1.0, t[last] + 1.0);
    let until = 0.5 * (d0 + d1);
    let from = until + 1.0;
    if selfcal {
        return selfcal_rows(&imp, until, from, &opts);
    }
    println!(
        "# gyrofree against the MIMU4444BT recording `{}`\n",
        path.display()
    );
    println!(
        "- estimator: {}{}",
        opts.estimator
            .as_deref()
            .unwrap_or_else(|| arrays::estimator::default_estimator(&imp.layout)),
        if opts.smoothed {
            ", its own output (on the timing-corrected data)"
        } else {
            ", its sign; Ω from the per-sample model (with the offsets)"
        }
    );
    for n in &imp.notes {
        println!("- {n}");
    }
    println!(
        "- dynamic phase t = {d0:.1}–{d1:.1} s; calibration on t < {until:.1} s, evaluation on \
         t ≥ {from:.1} s\n"
    );
    // Calibration on t < until with the reference, with or without the timing and the
    // dynamic fit (the rows of the table differ by these two only).
    let calibrate = |timing: bool, dynamic: bool| {
        calibrate_array(
            &imp.layout,
            t,
            &imp.rows,
            Some(reference),
            &CalibrateOptions {
                until: Some(until),
                timing,
                dynamic,
                ..CalibrateOptions::default()
            },
        )
    };
    let statics = calibrate(false, false)?;
    if study {
        return clock_study(&rec, &imp, &statics.layout, until);
    }
    if gap {
        return gap_study(&rec, &imp, &statics, until, from);
    }
    if perturb {
        let timed = calibrate(true, true)?;
        for (k, c) in timed
            .clocks
            .iter()
            .flat_map(|f| f.clocks.iter())
            .enumerate()
        {
            println!(
                "- imu{}: beat {:+.5}, phase {:.4} (perturbed input)",
                k + 1,
                c.beat,
                c.phase
            );
        }
        return Ok(());
    }
    let moved = calibrate(false, true)?;
    let timed = calibrate(true, true)?;
    for n in statics
        .notes
        .iter()
        .chain(moved.notes.iter().skip(2))
        .chain(timed.notes.iter().skip(2))
    {
        println!("- {n}");
    }
    // The gyro offsets projected on the accelerometers' Ω̇ (of the static layout's default
    // reconstruction without timing): the 62.5-Hz gyro's own differences are poor there.
    let base = reconstruct_record(
        &statics.layout,
        t,
        &imp.rows,
        &Timing::None,
        &RecordOptions::default(),
    )?;
    let accel0: Vec<Vec3> = base.motion.iter().map(|m| m.ang_accel).collect();
    let gyro_table = gyro_offsets_with(&rec, &accel0, &reference.saturated, 0.0);
    let end = t.partition_point(|&x| x < until);
    let (gyro_moved, gyro_fit) = arrays::calibrate::dynamic_calibration(
        &statics.layout,
        &t[..end],
        &imp.rows[..end],
        reference,
        &statics.still,
        Some(&gyro_table[..end]),
        &arrays::dynamic::DynamicOptions::default(),
    )?;
    println!(
        "- dynamic fit with the gyro offsets on {} samples: cost {:.1} → {:.1}, reference \
         rotation {:.3}°, delay {:.3} ms",
        gyro_fit.samples,
        gyro_fit.cost.0,
        gyro_fit.cost.1,
        gyro_fit.rotation.norm().to_degrees(),
        gyro_fit.delay * 1e3
    );
    let shifts = |f: &arrays::dynamic::DynamicFit| -> String {
        f.shift
            .iter()
            .zip(&f.shift_sigma)
            .map(|(d, s)| {
                format!(
                    "({:+.2}, {:+.2}, {:+.2}) ± {:.2}",
                    d.x * 1e3,
                    d.y * 1e3,
                    d.z * 1e3,
                    s.max() * 1e3
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(f) = &moved.dynamic {
        println!("- position changes (mm), no timing: {}", shifts(f));
    }
    if let Some(f) = &timed.dynamic {
        println!("- position changes (mm), with the clocks: {}", shifts(f));
    }
    println!(
        "- position changes (mm), with the gyro offsets: {}",
        shifts(&gyro_fit)
    );
    if let Some(fit) = &timed.clocks {
        // The beats found against the fundamental of each unit's gyro offsets (diagnostic).
        let dyn_idx: Vec<usize> = (0..t.len())
            .filter(|&i| t[i] >= d0 && gyro_table[i].iter().any(|v| *v != 0.0))
            .collect();
        let index = arrays::estimator::host_index(t);
        for (k, c) in fit.clocks.iter().enumerate() {
            let mut best = (0.0, 0.0);
            let mut f = 2e-4;
            while f < 0.1 {
                let (mut re, mut im) = (0.0, 0.0);
                for &i in &dyn_idx {
                    let a = -2.0 * std::f64::consts::PI * f * index[i];
                    re += gyro_table[i][k] * a.cos();
                    im += gyro_table[i][k] * a.sin();
                }
                if re * re + im * im > best.1 {
                    best = (f, re * re + im * im);
                }
                f += 5e-5;
            }
            // Correlation of the clock model's offsets with the gyro offsets on the moving
            // calibration samples.
            let (mut xy, mut xx, mut yy) = (0.0, 0.0, 0.0);
            for &i in dyn_idx.iter().filter(|&&i| t[i] < until) {
                let d =
                    arrays::timing::offsets_at(&fit.clocks, |u, x| fit.track.phase(u, x), index[i]);
                xy += d[k] * gyro_table[i][k];
                xx += d[k] * d[k];
                yy += gyro_table[i][k] * gyro_table[i][k];
            }
            println!(
                "- imu{}: beat {:+.5} cycles/sample (gyro offsets' fundamental {:.5}), phase {:.3}, \
                 offsets' correlation with the gyros' {:+.2}",
                k + 1,
                c.beat,
                best.0,
                c.phase,
                xy / (xx * yy).sqrt()
            );
        }
    }
    println!(
        "\n| model of the array | reference fit | n (abs(Ω) > 5) | median abs(ΔΩ) rad/s | 90 % | \
         relative | sign |\n|---|---|---|---|---|---|---|"
    );
    let clocks = timed
        .clocks
        .as_ref()
        .map(|c| Timing::Clocks(c.clocks.clone()))
        .unwrap_or(Timing::None);
    let gyro_offsets = Timing::Table(t.clone(), gyro_table);
    let map = |f: Option<&arrays::dynamic::DynamicFit>| f.map(|f| (f.rotation, f.delay));
    // The clocks on the static layout (the clocks are estimated before the dynamic fit).
    let mut clocked = statics.layout.clone();
    clocked.clock = timed.layout.clock.clone();
    let rows = [
        ("nominal", &imp.layout, Timing::None, None),
        (
            "+ static gain matrix and bias per triad",
            &statics.layout,
            Timing::None,
            None,
        ),
        (
            "+ positions, unit rotations, reference rotation and delay (dynamic fit)",
            &moved.layout,
            Timing::None,
            map(moved.dynamic.as_ref()),
        ),
        (
            "static + per-IMU clocks from the accelerometers alone",
            &clocked,
            clocks.clone(),
            None,
        ),
        (
            "static + dynamic fit + per-IMU clocks from the accelerometers alone",
            &timed.layout,
            clocks,
            map(timed.dynamic.as_ref()),
        ),
        (
            "static + per-sample offsets from the gyros (diagnostic)",
            &statics.layout,
            gyro_offsets.clone(),
            None,
        ),
        (
            "static + dynamic fit + per-sample offsets from the gyros (diagnostic)",
            &gyro_moved,
            gyro_offsets,
            Some((gyro_fit.rotation, gyro_fit.delay)),
        ),
    ];
    for (label, layout, timing, calibrated) in rows {
        let rr = reconstruct_record(layout, t, &imp.rows, &timing, &opts)?;
        if let Some(tn) = rr.tuning {
            eprintln!(
                "{label}: smoother noise ×{:.1}, jerk {:.3e} rad²/s⁵ from {} fast samples; {} \
                 branch jumps",
                tn.noise_factor,
                tn.jerk.unwrap_or(f64::NAN),
                tn.fast,
                rr.jumps
            );
        }
        let est: Vec<(f64, Vec3, Vec3)> = t
            .iter()
            .zip(&rr.motion)
            .map(|(&x, m)| (x, m.ang_rate, m.ang_accel))
            .collect();
        let mut modes = vec![(false, None), (true, None)];
        if calibrated.is_some() {
            modes.push((false, calibrated));
        }
        for (fit, reference_map) in modes {
            let e = evaluate(
                &est,
                reference,
                &EvalOptions {
                    from,
                    fit_reference: fit,
                    reference_map,
                    ..EvalOptions::default()
                },
                None,
            )?;
            println!(
                "| {label} | {} | {} | {:.3} | {:.3} | {:.1} % | {:.2} % |",
                if fit {
                    format!(
                        "fitted: rotation {:.2}°, delay {:.2} ms",
                        e.rotation.norm().to_degrees(),
                        1e3 * e.delay
                    )
                } else if reference_map.is_some() {
                    format!(
                        "calibrated: rotation {:.2}°, delay {:.2} ms",
                        e.rotation.norm().to_degrees(),
                        1e3 * e.delay
                    )
                } else {
                    "none".into()
                },
                e.fast_samples,
                e.median_fast,
                e.p90_fast,
                100.0 * e.relative_fast,
                100.0 * e.sign_agreement
            );
        }
    }
    Ok(())
}

/// Periodogram peaks of each unit's squared pattern, from the accelerometers' window patterns
/// and from the gyro offsets' normalised patterns (the diagnostic's truth).
fn clock_study(
    rec: &arrays::mimu::MimuRecording,
    imp: &arrays::import::Imported,
    layout: &arrays::layout::ArrayLayout,
    until: f64,
) -> Result<()> {
    use arrays::timing::{WINDOW, WindowPattern, coefficient, window_patterns};
    let t = &imp.t;
    let end = t.partition_point(|&x| x < until);
    let base = reconstruct_record(
        layout,
        &t[..end],
        &imp.rows[..end],
        &Timing::None,
        &RecordOptions::default(),
    )?;
    let model = arrays::timing::ArrayModel::new(layout, None)?;
    let p: Vec<Vec<f64>> = imp.rows[..end].iter().map(|y| model.calibrate(y)).collect();
    let omega: Vec<Vec3> = base.motion.iter().map(|m| m.ang_rate).collect();
    let index = arrays::estimator::host_index(&t[..end]);
    {
        // The least-squares route's statistics against the gyro offsets.
        let dt = arrays::estimator::host_step(&t[..end]);
        let from = t.partition_point(|&x| x < 495.0);
        let stats = arrays::clocks::sample_statistics(
            &model,
            &p[from..],
            &omega[from..],
            &index[from..],
            dt,
        );
        let gyro = gyro_offsets(rec, t);
        let (mut fb, mut ff) = (0.0, 0.0);
        let mut corr = [(0.0, 0.0, 0.0); 8];
        for s in &stats {
            let i = s.n.round() as usize;
            let d: Vec<f64> = gyro[i].iter().map(|v| v / dt).collect();
            if d.iter().all(|v| *v == 0.0) {
                continue;
            }
            for r in 0..8 {
                fb += d[r] * s.b[r];
                ff += d[r] * (0..8).map(|c| s.f[r * 8 + c] * d[c]).sum::<f64>();
            }
            let fm = nalgebra::DMatrix::from_row_slice(8, 8, &s.f);
            if let Ok(x) = fm
                .svd(true, true)
                .solve(&nalgebra::DVector::from_column_slice(&s.b), 1e-9)
            {
                for k in 0..8 {
                    corr[k].0 += x[k] * d[k];
                    corr[k].1 += x[k] * x[k];
                    corr[k].2 += d[k] * d[k];
                }
            }
        }
        println!(
            "{} samples with statistics; gyro offsets: cost change {:.1} per sample (−2δ·b + δᵀFδ), \
             best scale {:.3}",
            stats.len(),
            (-2.0 * fb + ff) / stats.len() as f64,
            fb / ff
        );
        let c: Vec<String> = corr
            .iter()
            .map(|(a, b, c)| format!("{:.2}", a / (b * c).sqrt()))
            .collect();
        println!(
            "correlation of per-sample LS offsets with the gyro offsets: {}",
            c.join(", ")
        );
        let fit = arrays::clocks::estimate_clocks_ls(
            &model,
            &p[from..],
            &omega[from..],
            &index[from..],
            dt,
            None,
        )?;
        println!(
            "LS clocks: explained per sample {:.1}, period {:.4} ms; beats {:?}",
            -fit.cost.1,
            fit.clocks[0].period * 1e3,
            fit.clocks
                .iter()
                .map(|c| (c.beat * 1e4).round() / 1e4)
                .collect::<Vec<_>>()
        );
    }
    let pats = window_patterns(&model, &p, &omega, &index);
    let mean_w = pats.iter().map(|p| p.weight).sum::<f64>() / pats.len() as f64;
    let moving: Vec<WindowPattern> = pats
        .iter()
        .filter(|p| p.weight >= 0.1 * mean_w)
        .cloned()
        .collect();
    let uniform: Vec<WindowPattern> = moving
        .iter()
        .map(|p| WindowPattern::new(p.center, p.pattern.clone(), 1.0, Some(p.metric.clone())))
        .collect();
    let gyro = gyro_offsets(rec, t);
    let gyro_pats: Vec<WindowPattern> = moving
        .iter()
        .filter_map(|p| {
            let i = index.partition_point(|&x| x < p.center);
            let mut d: Vec<f64> =
                (i.saturating_sub(2)..(i + 2).min(end)).fold(vec![0.0; 8], |mut acc, k| {
                    acc.iter_mut().zip(&gyro[k]).for_each(|(a, g)| *a += g);
                    acc
                });
            let m = d.iter().sum::<f64>() / 8.0;
            d.iter_mut().for_each(|v| *v -= m);
            let nrm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
            (nrm > 0.0).then(|| {
                d.iter_mut().for_each(|v| *v /= nrm);
                WindowPattern::new(p.center, d, 1.0, None)
            })
        })
        .collect();
    // Agreement of the accelerometer patterns with the gyro ones.
    let mut cosines: Vec<f64> = Vec::new();
    for (a, g) in moving.iter().zip(&gyro_pats) {
        if a.center == g.center {
            cosines.push(
                a.pattern
                    .iter()
                    .zip(&g.pattern)
                    .map(|(x, y)| x * y)
                    .sum::<f64>()
                    .abs(),
            );
        }
    }
    println!(
        "{} moving windows of {WINDOW}; median |cos| with the gyro patterns {:.3}",
        moving.len(),
        arrays::evaluate::quantile(&cosines, 0.5)
    );
    let span = moving[moving.len() - 1].center - moving[0].center;
    let df = 0.25 / span;
    let nf = (0.5 / WINDOW as f64 / df) as usize;
    for (name, set) in [
        ("weighted", &moving),
        ("uniform", &uniform),
        ("gyro", &gyro_pats),
    ] {
        println!("{name}:");
        for k in 0..8 {
            let power: Vec<f64> = (1..nf)
                .map(|i| {
                    let (re, im) = coefficient(set, k, i as f64 * df);
                    re * re + im * im
                })
                .collect();
            let mut peaks: Vec<(usize, f64)> = (1..power.len() - 1)
                .filter(|&i| power[i] >= power[i - 1] && power[i] >= power[i + 1])
                .map(|i| (i, power[i]))
                .collect();
            peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
            let top: Vec<String> = peaks
                .iter()
                .take(5)
                .map(|&(i, pw)| format!("{:.4} ({:.2})", (i + 1) as f64 * df, pw / peaks[0].1))
                .collect();
            println!("  imu{}: {}", k + 1, top.join(", "));
        }
    }
    Ok(())
}

/// One cell of the gap study: `median / 90 % / sign (rotation, delay)` of `est` scored from
/// `from`, with the reference's rotation and delay fitted (`fit`) or taken from `map`.
fn gap_cell(
    est: &[(f64, Vec3, Vec3)],
    reference: &arrays::evaluate::Reference,
    from: f64,
    fit: bool,
    map: Option<(Vec3, f64)>,
) -> Result<String> {
    let e = evaluate(
        est,
        reference,
        &EvalOptions {
            from,
            fit_reference: fit,
            reference_map: map,
            ..EvalOptions::default()
        },
        None,
    )?;
    Ok(format!(
        " {:.3} / {:.3} / {:.2} % ({:.2}°, {:.2} ms) |",
        e.median_fast,
        e.p90_fast,
        100.0 * e.sign_agreement,
        e.rotation.norm().to_degrees(),
        e.delay * 1e3
    ))
}
/// Per-sample, per-IMU offsets from the gyroscopes (the diagnostic of the table): each gyro's
/// residual after an affine fit to the mean of the eight (on the moving, unsaturated samples,
/// `|Ω| > 2 rad/s`), projected on the accelerometers' `Ω̇` (`accel`, per sample) where
/// `|Ω̇| > floor`, is `δ_i(n)` (to first order the gyro read `Ω(t + δ_i) ≈ Ω + δ_iΩ̇`);
/// saturated samples get none. Relative to the mean of the IMUs. On exp_1.bin this takes the
/// held-out median of the dynamic-fit row from 0.705 to 0.607 rad/s against the gyro's own
/// differences ([`gyro_offsets`]; `--gap-study`).
fn gyro_offsets_with(
    rec: &arrays::mimu::MimuRecording,
    accel: &[Vec3],
    saturated: &[bool],
    floor: f64,
) -> Vec<Vec<f64>> {
    let n = rec.packets;
    let units = arrays::mimu::IMUS;
    let mean: Vec<Vec3> = (0..n).map(|i| rec.mean_gyro(i)).collect();
    let fit_idx: Vec<usize> = (0..n)
        .filter(|&i| mean[i].norm() > 2.0 && !saturated[i])
        .collect();
    let mut table = vec![vec![0.0; units]; n];
    for k in 0..units {
        let mut ata = nalgebra::Matrix4::<f64>::zeros();
        let mut atb = nalgebra::Matrix4x3::<f64>::zeros();
        for &i in &fit_idx {
            let x = nalgebra::Vector4::new(mean[i].x, mean[i].y, mean[i].z, 1.0);
            ata += x * x.transpose();
            atb += x * rec.gyro[i][k].transpose();
        }
        let Some(inv) = ata.try_inverse() else {
            return table;
        };
        let fit = inv * atb;
        for i in 0..n {
            let d = accel[i];
            if d.norm() <= floor || saturated[i] {
                continue;
            }
            let x = nalgebra::Vector4::new(mean[i].x, mean[i].y, mean[i].z, 1.0);
            let e = rec.gyro[i][k] - fit.transpose() * x;
            table[i][k] = e.dot(&d) / d.norm_squared();
        }
    }
    for row in &mut table {
        let m = row.iter().sum::<f64>() / units as f64;
        row.iter_mut().for_each(|v| *v -= m);
    }
    table
}

/// `--gap-study`: where the held-out error goes, by variants of one step at a time. Every
/// variant solves the held-out samples per sample from the same start (the default
/// reconstruction of the static layout without timing: its sign and value) and is scored
/// with the reference fitted on the held-out part and with the calibrated map.
pub(crate) fn gap_study(
    rec: &arrays::mimu::MimuRecording,
    imp: &arrays::import::Imported,
    statics: &arrays::calibrate::ArrayCalibration,
    until: f64,
    from: f64,
) -> Result<()> {
    use arrays::dynamic::DynamicOptions;
    use arrays::layout::ArrayLayout;
    use arrays::timing::{ArrayModel, solve_sample};
    let t = &imp.t;
    let rows = &imp.rows;
    let reference = imp.reference.as_ref().context("a reference")?;
    let end = t.partition_point(|&x| x < until);
    let k0 = t.partition_point(|&x| x < from - 0.1);
    let base = reconstruct_record(
        &statics.layout,
        t,
        rows,
        &Timing::None,
        &RecordOptions::default(),
    )?;
    let omega0: Vec<Vec3> = base.motion.iter().map(|m| m.ang_rate).collect();
    let accel0: Vec<Vec3> = base.motion.iter().map(|m| m.ang_accel).collect();
    let b0 = (omega0.clone(), accel0.clone());
    #[derive(Clone, Copy)]
    struct Solve {
        passes: usize,
        second: bool,
        oracle: bool,
        track: bool,
        keep_jumps: bool,
    }
    let default_solve = Solve {
        passes: 2,
        second: true,
        oracle: false,
        track: false,
        keep_jumps: false,
    };
    let score = |label: &str,
                 layout: &ArrayLayout,
                 table: Option<&[Vec<f64>]>,
                 how: Solve,
                 map: Option<(Vec3, f64)>,
                 s0: &(Vec<Vec3>, Vec<Vec3>)|
     -> Result<()> {
        let model = ArrayModel::new(layout, None)?;
        let mut est = Vec::with_capacity(t.len() - k0);
        let (mut jumps, mut fast_jumps) = (0, 0);
        let solve_from = |i: usize, p: &[f64], start0: Vec3| -> Option<arrays::timing::SampleFit> {
            let delta = table.map(|tb| tb[i].as_slice());
            let (mut start, mut acc) = (start0, s0.1[i]);
            let mut fit = None;
            for _ in 0..how.passes {
                match solve_sample(&model, p, delta, how.second.then_some(acc), start) {
                    Some(f) => {
                        start = f.motion.ang_rate;
                        acc = f.motion.ang_accel;
                        fit = Some(f);
                    }
                    None => break,
                }
            }
            fit
        };
        let mut prev: Option<(f64, Vec3, Vec3)> = None;
        let mut oracle_far = 0;
        for i in k0..t.len() {
            let p = model.calibrate(&rows[i]);
            let start = if how.oracle {
                reference.rate[i]
            } else {
                s0.0[i]
            };
            let mut fit = solve_from(i, &p, start);
            if how.track
                && let Some((tp, wp, ap)) = prev
            {
                let guess = wp + ap * (t[i] - tp);
                if let Some(g) = solve_from(i, &p, guess)
                    && fit.is_none_or(|f| g.cost < f.cost)
                {
                    fit = Some(g);
                }
            }
            let (mut w, mut a) = fit
                .map(|f| (f.motion.ang_rate, f.motion.ang_accel))
                .unwrap_or((s0.0[i], s0.1[i]));
            if w.dot(&s0.0[i]) < 0.0 {
                w = -w;
            }
            if (w - s0.0[i]).norm() > 0.5 * s0.0[i].norm().max(1.0) {
                if how.oracle {
                    oracle_far += usize::from(reference.rate[i].norm() > 5.0);
                } else {
                    jumps += 1;
                    fast_jumps += usize::from(reference.rate[i].norm() > 5.0);
                    if !how.keep_jumps {
                        w = s0.0[i];
                        a = s0.1[i];
                    }
                }
            }
            prev = Some((t[i], w, a));
            est.push((t[i], w, a));
        }
        if how.oracle {
            eprintln!("{label}: {oracle_far} fast samples far from the start");
        }
        {
            // Wrong signs: (t, |Ω_ref|, cos(Ω̂, Ω_ref), cos(start, Ω_ref)).
            let mut bad = Vec::new();
            for (k, &(ti, w, _)) in est.iter().enumerate() {
                let i = k0 + k;
                let g = reference.rate[i];
                if ti >= from && !reference.saturated[i] && g.norm() > 5.0 && w.dot(&g) < 0.0 {
                    bad.push(format!(
                        "{ti:.2}:{:.0}:{:+.2}:{:+.2}",
                        g.norm(),
                        w.dot(&g) / (w.norm() * g.norm()),
                        s0.0[i].dot(&g) / (s0.0[i].norm() * g.norm())
                    ));
                }
            }
            eprintln!("{label}: wrong sign {}", bad.join(" "));
        }
        let mut line = format!("| {label} |");
        for (fit, m) in [(true, None), (false, map)] {
            if !fit && m.is_none() {
                line += " – |";
                continue;
            }
            line += &gap_cell(&est, reference, from, fit, m)?;
        }
        println!("{line} {jumps} ({fast_jumps} fast) |");
        Ok(())
    };
    let dynfit = |layout: &ArrayLayout,
                  table: Option<&[Vec<f64>]>,
                  opts: &DynamicOptions|
     -> Result<(ArrayLayout, Option<(Vec3, f64)>)> {
        let (lay, fit) = arrays::calibrate::dynamic_calibration(
            layout,
            &t[..end],
            &rows[..end],
            reference,
            &statics.still,
            table.map(|tb| &tb[..end]),
            opts,
        )?;
        eprintln!(
            "dynamic fit: {} samples, cost {:.1} → {:.1}, rotation {:.3}°, delay {:.3} ms, {} \
             down-weighted",
            fit.samples,
            fit.cost.0,
            fit.cost.1,
            fit.rotation.norm().to_degrees(),
            fit.delay * 1e3,
            fit.downweighted
        );
        Ok((lay, Some((fit.rotation, fit.delay))))
    };
    println!(
        "| variant | fitted: median / 90 % / sign (rotation, delay) | calibrated map | jumps |\n\
         |---|---|---|---|"
    );
    let dopt = DynamicOptions::default();
    let st = &statics.layout;
    // The start and sign from the smoother run again on the timing-corrected data.
    let resmoothed = |layout: &ArrayLayout, table: &[Vec<f64>]| -> Result<(Vec<Vec3>, Vec<Vec3>)> {
        let r = reconstruct_record(
            layout,
            t,
            rows,
            &Timing::Table(t.clone(), table.to_vec()),
            &RecordOptions {
                smoothed: true,
                ..RecordOptions::default()
            },
        )?;
        Ok((
            r.motion.iter().map(|m| m.ang_rate).collect(),
            r.motion.iter().map(|m| m.ang_accel).collect(),
        ))
    };
    score("static, no timing", st, None, default_solve, None, &b0)?;
    let table_a = gyro_offsets(rec, t);
    score(
        "static, gyro offsets (current)",
        st,
        Some(&table_a),
        default_solve,
        None,
        &b0,
    )?;
    let (lay_a, map_a) = dynfit(st, Some(&table_a), &dopt)?;
    score(
        "dynamic fit, gyro offsets (current)",
        &lay_a,
        Some(&table_a),
        default_solve,
        map_a,
        &b0,
    )?;
    for floor in [300.0, 100.0, 0.0] {
        let tb = gyro_offsets_with(rec, &accel0, &reference.saturated, floor);
        score(
            &format!("static, gyro offsets on the accelerometers' Ω̇ (|Ω̇| > {floor})"),
            st,
            Some(&tb),
            default_solve,
            None,
            &b0,
        )?;
        let (lay, map) = dynfit(st, Some(&tb), &dopt)?;
        score(
            &format!("dynamic fit, gyro offsets on the accelerometers' Ω̇ (|Ω̇| > {floor})"),
            &lay,
            Some(&tb),
            default_solve,
            map,
            &b0,
        )?;
    }
    let table_b = gyro_offsets_with(rec, &accel0, &reference.saturated, 0.0);
    let (lay_b, map_b) = dynfit(st, Some(&table_b), &dopt)?;
    // Weights: equal per axis instead of the noise column.
    let mut equal = st.clone();
    equal.noise = None;
    score(
        "equal weights, static, gyro offsets on Ω̇",
        &equal,
        Some(&table_b),
        default_solve,
        None,
        &b0,
    )?;
    let (lay_e, map_e) = dynfit(&equal, Some(&table_b), &dopt)?;
    score(
        "equal weights, dynamic fit, gyro offsets on Ω̇",
        &lay_e,
        Some(&table_b),
        default_solve,
        map_e,
        &b0,
    )?;
    // The library's reconstruction, old and new rules.
    let full = |label: &str,
                layout: &ArrayLayout,
                timing: &Timing,
                o: &RecordOptions,
                map: Option<(Vec3, f64)>|
     -> Result<()> {
        let r = reconstruct_record(layout, t, rows, timing, o)?;
        let est: Vec<(f64, Vec3, Vec3)> = t
            .iter()
            .zip(&r.motion)
            .map(|(&x, m)| (x, m.ang_rate, m.ang_accel))
            .collect();
        let mut line = format!("| {label} (reconstruct_record) |");
        for (fit, m) in [(true, None), (false, map)] {
            line += &gap_cell(&est, reference, from, fit, m)?;
        }
        let cal = evaluate(
            &est,
            reference,
            &EvalOptions {
                from: 495.0,
                until,
                fit_reference: false,
                reference_map: map,
                ..EvalOptions::default()
            },
            None,
        )?;
        line += &format!(
            " calibration part {:.3} / {:.3} / {:.2} % |",
            cal.median_fast,
            cal.p90_fast,
            100.0 * cal.sign_agreement
        );
        println!("{line} {} |", r.jumps);
        let mut bad = Vec::new();
        for (i, &(ti, w, _)) in est.iter().enumerate() {
            let g = reference.rate[i];
            if ti >= from && !reference.saturated[i] && g.norm() > 5.0 && w.dot(&g) < 0.0 {
                let amax = rows[i].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                bad.push(format!(
                    "{ti:.2}:{:.0}:{:+.2}:{amax:.0}",
                    g.norm(),
                    w.dot(&g) / (w.norm() * g.norm())
                ));
            }
        }
        eprintln!("{label}: wrong sign {}", bad.join(" "));
        Ok(())
    };
    let tim_b = Timing::Table(t.clone(), table_b.clone());
    let old = RecordOptions {
        branch_fallback: true,
        step1_sign: true,
        ..RecordOptions::default()
    };
    {
        let full_scale = 32767.0 * 9.80665 / 2048.0;
        let clipped = (0..t.len())
            .filter(|&i| t[i] >= from && rows[i].iter().any(|v| v.abs() >= 0.999 * full_scale))
            .count();
        let fast_clipped = (0..t.len())
            .filter(|&i| {
                t[i] >= from
                    && reference.rate[i].norm() > 5.0
                    && !reference.saturated[i]
                    && rows[i].iter().any(|v| v.abs() >= 0.999 * full_scale)
            })
            .count();
        eprintln!(
            "held-out samples with an accelerometer axis at full scale: {clipped} ({fast_clipped} fast, unsaturated gyro)"
        );
    }
    for (name, o) in [
        ("new default", RecordOptions::default()),
        ("old rules", old.clone()),
        (
            "branch fallback only",
            RecordOptions {
                branch_fallback: true,
                ..RecordOptions::default()
            },
        ),
        (
            "step-1 sign only",
            RecordOptions {
                step1_sign: true,
                ..RecordOptions::default()
            },
        ),
        (
            "no restart",
            RecordOptions {
                no_restart: true,
                ..RecordOptions::default()
            },
        ),
    ] {
        full(
            &format!("dynamic fit, gyro offsets on Ω̇, {name}"),
            &lay_b,
            &tim_b,
            &o,
            map_b,
        )?;
    }
    if std::env::var("GAP_CLOCKS").is_ok() {
        let timed = calibrate_array(
            &imp.layout,
            t,
            rows,
            Some(reference),
            &CalibrateOptions {
                until: Some(until),
                ..CalibrateOptions::default()
            },
        )?;
        let clocks = Timing::Clocks(timed.clocks.as_ref().context("clocks")?.clocks.clone());
        let map = timed.dynamic.as_ref().map(|f| (f.rotation, f.delay));
        let cl = timed.clocks.as_ref().context("clocks")?.clocks.clone();
        for (tracks, block) in [
            (2, 250),
            (2, 1000),
            (3, 1000),
            (2, 1500),
            (2, 2000),
            (3, 2000),
            (2, 3000),
        ] {
            full(
                &format!("dynamic fit + clocks, {tracks} tracks, block {block}"),
                &timed.layout,
                &clocks,
                &RecordOptions {
                    tracks: Some(tracks),
                    block: Some(block),
                    ..RecordOptions::default()
                },
                map,
            )?;
        }
        full(
            "dynamic fit + clocks, no restart",
            &timed.layout,
            &clocks,
            &RecordOptions {
                no_restart: true,
                ..RecordOptions::default()
            },
            map,
        )?;
        // The rows of the attribution measured along the way (blocks of 250, no restart).
        let older = RecordOptions {
            block: Some(250),
            no_restart: true,
            ..RecordOptions::default()
        };
        full(
            "clocks on the layout of the dynamic fit with the gyro offsets",
            &lay_b,
            &clocks,
            &RecordOptions::default(),
            map_b,
        )?;
        for (name, o) in [
            (
                "block 250, no restart, single track",
                RecordOptions {
                    single_track: true,
                    ..older.clone()
                },
            ),
            (
                "block 250, no restart, 3 tracks",
                RecordOptions {
                    tracks: Some(3),
                    ..older.clone()
                },
            ),
            ("block 250, no restart", older.clone()),
        ] {
            full(
                &format!("dynamic fit + clocks, {name}"),
                &timed.layout,
                &clocks,
                &o,
                map,
            )?;
        }
        for f in [0.7, 1.4] {
            let scaled: Vec<arrays::layout::ClockModel> = cl
                .iter()
                .map(|c| arrays::layout::ClockModel {
                    period: c.period * f,
                    ..*c
                })
                .collect();
            full(
                &format!("dynamic fit + clocks, period ×{f}, block 250, no restart"),
                &timed.layout,
                &Timing::Clocks(scaled),
                &older,
                map,
            )?;
        }
        if std::env::var("GAP_SKIP").is_ok() {
            return Ok(());
        }
        {
            // The clocks' beats with phases tracked on the gyro offsets' window patterns.
            use arrays::timing::{WINDOW, WindowPattern, offsets_at, track_phases_fit};
            let index = arrays::estimator::host_index(t);
            let mut pats = Vec::new();
            for start in (0..t.len().saturating_sub(WINDOW - 1)).step_by(WINDOW) {
                let mut d = vec![0.0; cl.len()];
                for i in start..start + WINDOW {
                    d.iter_mut().zip(&table_b[i]).for_each(|(a, g)| *a += g);
                }
                let m = d.iter().sum::<f64>() / d.len() as f64;
                d.iter_mut().for_each(|v| *v -= m);
                let nrm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
                if nrm > 0.0 {
                    d.iter_mut().for_each(|v| *v /= nrm);
                    let c = (index[start] + index[start + WINDOW - 1]) / 2.0;
                    pats.push(WindowPattern::new(c, d, 1.0, None));
                }
            }
            let beats: Vec<f64> = cl.iter().map(|c| c.beat).collect();
            let ph: Vec<f64> = cl.iter().map(|c| c.phase).collect();
            let track = track_phases_fit(&pats, &beats, &ph);
            let off: Vec<Vec<f64>> = index
                .iter()
                .map(|&k| offsets_at(&cl, |u, x| track.phase(u, x), k))
                .collect();
            // Scale of the gyro offsets against the model's (least squares).
            let (mut xy, mut xx) = (0.0, 0.0);
            for i in 0..t.len() {
                if table_b[i].iter().any(|v| *v != 0.0) && reference.rate[i].norm() > 5.0 {
                    for k in 0..cl.len() {
                        xy += off[i][k] * table_b[i][k];
                        xx += off[i][k] * off[i][k];
                    }
                }
            }
            eprintln!(
                "gyro offsets against the gyro-tracked clock model: scale {:.3}",
                xy / xx
            );
            full(
                "clocks' beats, phases tracked on the gyro offsets",
                &timed.layout,
                &Timing::Table(t.clone(), off.clone()),
                &RecordOptions::default(),
                map,
            )?;
            full(
                "clocks' beats, phases tracked on the gyro offsets, gyro-offset layout",
                &lay_b,
                &Timing::Table(t.clone(), off),
                &RecordOptions::default(),
                map_b,
            )?;
        }
        for (name, o) in [
            ("new default", RecordOptions::default()),
            ("old rules", old.clone()),
        ] {
            full(
                &format!("dynamic fit + clocks, {name}"),
                &timed.layout,
                &clocks,
                &o,
                map,
            )?;
        }
    }
    let b2 = resmoothed(&lay_b, &table_b)?;
    score(
        "dynamic fit, gyro offsets on Ω̇, the smoother's own output on corrected data",
        &lay_b,
        None,
        Solve {
            passes: 0,
            ..default_solve
        },
        map_b,
        &b2,
    )?;
    score(
        "dynamic fit, gyro offsets on Ω̇, started from the smoother on corrected data",
        &lay_b,
        Some(&table_b),
        default_solve,
        map_b,
        &b2,
    )?;
    score(
        "dynamic fit, gyro offsets on Ω̇, started from the smoother on corrected data, jumps kept",
        &lay_b,
        Some(&table_b),
        Solve {
            keep_jumps: true,
            ..default_solve
        },
        map_b,
        &b2,
    )?;
    for (name, how) in [
        (
            "1 pass",
            Solve {
                passes: 1,
                ..default_solve
            },
        ),
        (
            "no second-order term",
            Solve {
                second: false,
                ..default_solve
            },
        ),
        (
            "4 passes",
            Solve {
                passes: 4,
                ..default_solve
            },
        ),
        (
            "started from the reference (oracle)",
            Solve {
                oracle: true,
                ..default_solve
            },
        ),
        (
            "jumps kept",
            Solve {
                keep_jumps: true,
                ..default_solve
            },
        ),
        (
            "tracked start",
            Solve {
                track: true,
                ..default_solve
            },
        ),
        (
            "tracked start, jumps kept",
            Solve {
                track: true,
                keep_jumps: true,
                ..default_solve
            },
        ),
    ] {
        score(
            &format!("dynamic fit, gyro offsets on Ω̇, {name}"),
            &lay_b,
            Some(&table_b),
            how,
            map_b,
            &b0,
        )?;
    }
    for huber in [1e9, 4.0] {
        let (lay, map) = dynfit(st, Some(&table_b), &DynamicOptions { huber, ..dopt })?;
        score(
            &format!("dynamic fit (Huber {huber}), gyro offsets on Ω̇"),
            &lay,
            Some(&table_b),
            default_solve,
            map,
            &b0,
        )?;
    }
    Ok(())
}

/// `--selfcal`: the positions self-calibrated from the accelerometers alone (`calibrate_array`
/// without a reference, `CalibrateOptions::self_calibrate`), against those of the
/// gyro-referenced dynamic fit, and the held-out rows with them (without and with the clocks
/// estimated on the self-calibrated layout).
fn selfcal_rows(
    imp: &arrays::import::Imported,
    until: f64,
    from: f64,
    opts: &RecordOptions,
) -> Result<()> {
    let t = &imp.t;
    let reference = imp
        .reference
        .as_ref()
        .context("the import has a reference")?;
    let with_gyro = calibrate_array(
        &imp.layout,
        t,
        &imp.rows,
        Some(reference),
        &CalibrateOptions {
            until: Some(until),
            timing: false,
            ..CalibrateOptions::default()
        },
    )?;
    let dynamic = with_gyro.dynamic.as_ref().context("the dynamic fit ran")?;
    let own = |timing: bool, fix_scale: bool| {
        calibrate_array(
            &imp.layout,
            t,
            &imp.rows,
            None,
            &CalibrateOptions {
                until: Some(until),
                timing,
                self_calibrate: true,
                selfcal_options: arrays::selfcal::SelfCalOptions {
                    fix_scale,
                    ..Default::default()
                },
                ..CalibrateOptions::default()
            },
        )
    };
    let plain = own(false, false)?;
    let timed = own(true, false)?;
    let shape = own(false, true)?;
    let shape_timed = own(true, true)?;
    for n in timed.notes.iter().chain(shape_timed.notes.iter().skip(2)) {
        println!("- {n}");
    }
    for (what, cal) in [("free scale", &plain), ("scale held", &shape)] {
        let fit = cal.selfcal.as_ref().context("the self-calibration ran")?;
        selfcal_positions(what, fit, dynamic);
    }
    println!(
        "\n| model of the array | reference fit | n (abs(Ω) > 5) | median abs(ΔΩ) rad/s | 90 % | \
         relative | sign |\n|---|---|---|---|---|---|---|"
    );
    let clocks = |c: &arrays::calibrate::ArrayCalibration| {
        c.clocks
            .as_ref()
            .map(|c| Timing::Clocks(c.clocks.clone()))
            .unwrap_or(Timing::None)
    };
    let rows = [
        (
            "static + gyro-referenced dynamic fit (positions only used)",
            &with_gyro.layout,
            Timing::None,
        ),
        (
            "static + self-calibrated positions (no reference)",
            &plain.layout,
            Timing::None,
        ),
        (
            "static + self-calibrated positions + clocks from the accelerometers alone",
            &timed.layout,
            clocks(&timed),
        ),
        (
            "static + self-calibrated shape, scale held (no reference)",
            &shape.layout,
            Timing::None,
        ),
        (
            "static + self-calibrated shape, scale held + clocks from the accelerometers alone",
            &shape_timed.layout,
            clocks(&shape_timed),
        ),
    ];
    selfcal_table(imp, from, opts, &rows)
}

/// The self-calibrated position changes against the gyro-referenced ones.
fn selfcal_positions(
    what: &str,
    fit: &arrays::selfcal::SelfCalFit,
    dynamic: &arrays::dynamic::DynamicFit,
) {
    let mm = |v: &Vec3| format!("({:+.2}, {:+.2}, {:+.2})", v.x * 1e3, v.y * 1e3, v.z * 1e3);
    let mut d2 = 0.0;
    for (u, ((a, s), b)) in fit
        .shift
        .iter()
        .zip(&fit.shift_sigma)
        .zip(&dynamic.shift)
        .enumerate()
    {
        d2 += (a - b).norm_squared();
        println!(
            "- imu{} ({what}): self-calibrated {} ± {:.3} mm, gyro-referenced {} mm",
            u + 1,
            mm(a),
            s.max() * 1e3,
            mm(b)
        );
    }
    println!(
        "- {what}: RMS difference per component {:.3} mm; self-calibrated scale {:.4} ± {:.4}, \
         {} density {:.3e} {}, variance factor {:.1}, {} samples, {} iterations",
        (d2 / (3 * fit.shift.len()) as f64).sqrt() * 1e3,
        fit.scale.0,
        fit.scale.1,
        fit.process.density_name().0,
        fit.density,
        fit.process.density_name().1,
        fit.variance_factor,
        fit.samples,
        fit.iterations
    );
}

/// The held-out rows of `--selfcal`.
fn selfcal_table(
    imp: &arrays::import::Imported,
    from: f64,
    opts: &RecordOptions,
    rows: &[(&str, &arrays::layout::ArrayLayout, Timing)],
) -> Result<()> {
    let t = &imp.t;
    let reference = imp
        .reference
        .as_ref()
        .context("the import has a reference")?;
    for (label, layout, timing) in rows {
        let rr = reconstruct_record(layout, t, &imp.rows, timing, opts)?;
        let est: Vec<(f64, Vec3, Vec3)> = t
            .iter()
            .zip(&rr.motion)
            .map(|(&x, m)| (x, m.ang_rate, m.ang_accel))
            .collect();
        for fit_reference in [false, true] {
            let e = evaluate(
                &est,
                reference,
                &EvalOptions {
                    from,
                    fit_reference,
                    ..EvalOptions::default()
                },
                None,
            )?;
            println!(
                "| {label} | {} | {} | {:.3} | {:.3} | {:.1} % | {:.2} % |",
                if fit_reference {
                    format!(
                        "fitted: rotation {:.2}°, delay {:.2} ms",
                        e.rotation.norm().to_degrees(),
                        1e3 * e.delay
                    )
                } else {
                    "none".into()
                },
                e.fast_samples,
                e.median_fast,
                e.p90_fast,
                100.0 * e.relative_fast,
                100.0 * e.sign_agreement
            );
        }
    }
    Ok(())
}
