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
                     [--smoothed] [--clock-study] [--perturb] [--selfcal]";

struct Args {
    data: PathBuf,
    opts: RecordOptions,
    clock_study: bool,
    perturb: bool,
    selfcal: bool,
}

fn parse(args: &[String]) -> Result<Args> {
    let mut data = crate::root().join("crates/arrays/tests/data/exp_1_excerpt.bin");
    let mut opts = RecordOptions::default();
    let mut clock_study = false;
    let mut perturb = false;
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
            "--selfcal" => selfcal = true,
            _ => bail!(USAGE),
        }
    }
    Ok(Args {
        data,
        opts,
        clock_study,
        perturb,
        selfcal,
    })
}

/// Per-sample, per-IMU offsets from the gyroscopes (REALDATA.md's diagnostic): each gyro's
/// residual after an affine fit to the mean of the eight, projected on `Ω̇` (central
/// differences of the mean), is `δ_i(n)`; samples with `|Ω̇| < 300 rad/s²` get no offset.
/// Relative to the mean of the IMUs.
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
    let gyro_table = gyro_offsets(&rec, t);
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
            "+ positions, reference rotation and delay (dynamic fit)",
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
         jerk density {:.3e} rad²/s⁵, variance factor {:.1}, {} samples, {} iterations",
        (d2 / (3 * fit.shift.len()) as f64).sqrt() * 1e3,
        fit.scale.0,
        fit.scale.1,
        fit.jerk,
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
