//! The units' clocks from the accelerometers alone by least squares on per-sample timing
//! statistics (the route `calibrate-array` uses; module `timing` holds the model and the
//! window-pattern route).
//!
//! # Per-sample statistics
//! At the no-timing solution `(σ_L, Ω̇, Ω)` of sample `n` the projected residual
//! `r_n = P₀W(p_n − q(Ω))` is, to first order in the offsets `δ` and in a correction `ΔΩ`,
//! `r_n ≈ P₀ A_n δ + P₀ J_n ΔΩ` with `A_n[j, u(j)] = W_j (s_j·σ̇_L + c_j·Ω̈ + 2ΩᵀM_jΩ̇)` and
//! `J_n = W·∂q/∂Ω`. The rates `σ̇_L`, `Ω̈` are taken from central differences of the
//! sample's neighbours' `σ_L`, `Ω̇` (only here, to give the timing columns their scale and
//! sign: the window patterns of module `timing` leave both free and come out dominated by
//! noise on the MIMU4444BT, whose triads sit in pairs at the same x, y). With `ΔΩ` eliminated
//! (`B_n = (I − Π_J) P₀ A_n`), a sample enters the clock fit only through `b_n = B_nᵀ r_n` and
//! `F_n = B_nᵀ B_n`: `‖r_n − B_n δ‖² = const − 2δ·b_n + δᵀF_nδ`.
//!
//! # The clock fit
//! With `δ_n = T(f̄_n − f_n)`, `f_u(n) = frac(φ_u + s_u n)`, and `C` the centring across
//! units, the cost is `2T Σ f_n·Cb_n + T² Σ f_nᵀCF_nCf_n`: minimised over `T` in closed form,
//! `T* = −Σ f·Cb / Σ fᵀCFCf` (which must be positive — this fixes the global sign the window
//! patterns cannot see) and `cost* = −(Σ f·Cb)² / Σ fᵀCFCf`. Beats and phases are found by
//! coordinate sweeps (each unit on a full grid of signed beats in `±`[`crate::timing::MAX_BEAT`]
//! and 32 phases, then a finer local grid), from a start by the periodogram of the per-sample
//! least-squares offsets. The phases are then tracked per block of [`crate::timing::BLOCK`]
//! samples by the same cost.

use kinematics::Vec3;
use nalgebra::{DMatrix, DVector};

use crate::ArrayError;
use crate::layout::ClockModel;
use crate::lsq::{LeastSquares, centred_basis};
use crate::timing::{
    ArrayModel, BLOCK, ClockFit, FRAC_SMALL, MAX_BEAT, PhaseTrack, coordinate_sweeps, frac_small,
};

/// The timing statistics of one sample (module doc).
#[derive(Clone, Debug)]
pub struct SampleStats {
    /// Host sample index.
    pub n: f64,
    /// `C b_n`.
    pub b: Vec<f64>,
    /// `C F_n C`, row-major `U×U`.
    pub f: Vec<f64>,
}

/// The statistics of every sample with both neighbours (consecutive host samples) and a
/// residual above the noise level (`χ²` over `N − 6` of at least 2 per equation: below, the
/// sample holds no timing signal).
pub fn sample_statistics(
    model: &ArrayModel,
    p: &[Vec<f64>],
    omega: &[Vec3],
    index: &[f64],
    dt: f64,
) -> Vec<SampleStats> {
    let n = model.len();
    let u = model.units;
    let h = model.h(None);
    let svd = h.clone().svd(true, true);
    let Some(hu) = svd.u.clone() else {
        return Vec::new();
    };
    let q0 = hu.columns(0, 6).into_owned();
    // σ_L, Ω̇ per sample at the no-timing Ω.
    let data = |i: usize| -> DVector<f64> {
        DVector::from_fn(n, |j, _| {
            model.weight[j] * (p[i][j] - omega[i].dot(&(model.form[j] * omega[i])))
        })
    };
    let x: Vec<DVector<f64>> = (0..p.len())
        .map(|i| {
            svd.solve(&data(i), 1e-12)
                .unwrap_or_else(|_| DVector::zeros(6))
        })
        .collect();
    let centre = |v: &mut [f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        v.iter_mut().for_each(|x| *x -= m);
    };
    let mut out = Vec::new();
    for i in 1..p.len().saturating_sub(1) {
        if (index[i + 1] - index[i] - 1.0).abs() > 1e-6
            || (index[i] - index[i - 1] - 1.0).abs() > 1e-6
        {
            continue;
        }
        let d = data(i);
        let r = &d - &q0 * (q0.transpose() * &d);
        if r.norm_squared() < 2.0 * (n - 6) as f64 {
            continue;
        }
        let rate = (&x[i + 1] - &x[i - 1]) / 2.0; // per host sample
        let (fd, wdd) = (
            Vec3::new(rate[0], rate[1], rate[2]),
            Vec3::new(rate[3], rate[4], rate[5]),
        );
        let wd = Vec3::new(x[i][3], x[i][4], x[i][5]);
        let w = omega[i];
        // Offsets in host samples (δ/Δt): the rates per host sample, the second-order term
        // times Δt.
        let mut a = DMatrix::zeros(n, u + 3);
        for j in 0..n {
            a[(j, model.unit[j])] = model.weight[j]
                * (model.dir[j].dot(&fd)
                    + model.lever[j].dot(&wdd)
                    + 2.0 * w.dot(&(model.form[j] * wd)) * dt);
            let g = model.form[j] * w * 2.0;
            for c in 0..3 {
                a[(j, u + c)] = model.weight[j] * g[c];
            }
        }
        let pa = &a - &q0 * (q0.transpose() * &a);
        // Eliminate ΔΩ: project the first U columns and r off the last three.
        let jcols = pa.columns(u, 3).into_owned();
        let qj = jcols.qr().q();
        let bmat = {
            let b0 = pa.columns(0, u).into_owned();
            &b0 - &qj * (qj.transpose() * &b0)
        };
        let rr = &r - &qj * (qj.transpose() * &r);
        let mut b: Vec<f64> = (bmat.transpose() * &rr).iter().copied().collect();
        let fm = bmat.transpose() * &bmat;
        centre(&mut b);
        // C F C.
        let mut f = vec![0.0; u * u];
        let rowm: Vec<f64> = (0..u)
            .map(|r| (0..u).map(|c| fm[(r, c)]).sum::<f64>() / u as f64)
            .collect();
        let all = rowm.iter().sum::<f64>() / u as f64;
        for r in 0..u {
            for c in 0..u {
                f[r * u + c] = fm[(r, c)] - rowm[r] - rowm[c] + all;
            }
        }
        out.push(SampleStats { n: index[i], b, f });
    }
    out
}

/// `(Σ f·b, Σ fᵀFf)` over `stats` for clocks `beats`, `phases` (at host sample 0).
pub fn sums(stats: &[SampleStats], beats: &[f64], phases: &[f64]) -> (f64, f64) {
    let u = beats.len();
    let (mut fb, mut ff) = (0.0, 0.0);
    let mut f = vec![0.0; u];
    for s in stats {
        for v in 0..u {
            let x = phases[v] + beats[v] * s.n;
            f[v] = x - x.floor();
        }
        for r in 0..u {
            fb += f[r] * s.b[r];
            let row = &s.f[r * u..(r + 1) * u];
            ff += f[r] * row.iter().zip(&f).map(|(a, b)| a * b).sum::<f64>();
        }
    }
    (fb, ff)
}

/// The period `T*` (in host samples: δ = T*·Δt·(f̄ − f)) and the cost reduction
/// `(Σ f·b)²/Σ fᵀFf` of clocks; the reduction counts only when `T* > 0`.
pub fn reduction(fb: f64, ff: f64) -> (f64, f64) {
    if ff <= 0.0 {
        return (0.0, 0.0);
    }
    let t = -fb / ff;
    (t, if t > 0.0 { fb * fb / ff } else { 0.0 })
}

/// The best `(beat, phase)` of unit `k` on grids, the others held: the reduction and the pair.
fn best_for_unit(
    stats: &[SampleStats],
    beats: &[f64],
    phases: &[f64],
    k: usize,
    beat_grid: &[f64],
    phase_grid: &[f64],
) -> (f64, f64, f64) {
    let u = beats.len();
    // Per sample: Σ_{v≠k} f_v b_v, Σ_{v,w≠k} f_v F_vw f_w, Σ_{v≠k} F_kv f_v.
    let mut o = Vec::with_capacity(stats.len());
    let mut f = vec![0.0; u];
    for s in stats {
        for v in 0..u {
            let x = phases[v] + beats[v] * s.n;
            f[v] = if v == k { 0.0 } else { x - x.floor() };
        }
        let mut ob = 0.0;
        let mut of = 0.0;
        for r in 0..u {
            ob += f[r] * s.b[r];
            let row = &s.f[r * u..(r + 1) * u];
            of += f[r] * row.iter().zip(&f).map(|(a, b)| a * b).sum::<f64>();
        }
        let ok: f64 = (0..u).map(|v| s.f[k * u + v] * f[v]).sum();
        o.push((ob, of, ok, s.b[k], s.f[k * u + k]));
    }
    let mut best = (f64::NEG_INFINITY, beats[k], phases[k]);
    // The sums of every phase of one beat side by side, each over the samples in their order
    // (the same sums as one cell at a time, bit for bit: `frac_small` is `x - x.floor()`).
    let small_phases = phase_grid.iter().all(|p| p.abs() < FRAC_SMALL);
    let mut fb = vec![0.0; phase_grid.len()];
    let mut ff = vec![0.0; phase_grid.len()];
    for &sk in beat_grid {
        fb.iter_mut().for_each(|v| *v = 0.0);
        ff.iter_mut().for_each(|v| *v = 0.0);
        for (s, &(ob, of, ok, bk, fkk)) in stats.iter().zip(&o) {
            let y = sk * s.n;
            let cell = |fb: &mut f64, ff: &mut f64, fk: f64| {
                *fb += ob + fk * bk;
                *ff += of + 2.0 * fk * ok + fkk * fk * fk;
            };
            if small_phases && y.abs() < FRAC_SMALL {
                for ((b, f), &ph) in fb.iter_mut().zip(ff.iter_mut()).zip(phase_grid) {
                    cell(b, f, frac_small(ph + y));
                }
            } else {
                for ((b, f), &ph) in fb.iter_mut().zip(ff.iter_mut()).zip(phase_grid) {
                    let x = ph + y;
                    cell(b, f, x - x.floor());
                }
            }
        }
        for ((&b, &f), &ph) in fb.iter().zip(&ff).zip(phase_grid) {
            let (_, red) = reduction(b, f);
            if red > best.0 {
                best = (red, sk, ph);
            }
        }
    }
    best
}

/// Fits signed beats and phases by coordinate sweeps (module doc) from `start` beats.
pub fn fit_clocks(stats: &[SampleStats], start: &[f64]) -> (Vec<f64>, Vec<f64>, f64) {
    let units = start.len();
    let mut beats = start.to_vec();
    let mut phases: Vec<f64> = (0..units).map(|k| k as f64 / units as f64).collect();
    if stats.len() < 2 {
        return (beats, phases, 0.0);
    }
    let span = (stats[stats.len() - 1].n - stats[0].n).max(1.0);
    let step = 0.25 / span;
    let best = |b: &[f64], p: &[f64], k: usize, bg: &[f64], pg: &[f64]| {
        best_for_unit(stats, b, p, k, bg, pg)
    };
    coordinate_sweeps(&mut beats, &mut phases, step, 1e-9, &best);
    let phase32: Vec<f64> = (0..32).map(|i| i as f64 / 32.0).collect();
    // Discrete moves the sweeps cannot make one unit at a time: a unit's beat negated, and a
    // pair's beats swapped and negated (`(s_i, s_j) → (−s_j, −s_i)`: two triads at the same
    // x, y are seen mostly through the sum of their offsets, which such a pair nearly
    // reproduces). Each with the phases of the moved units re-fitted on the full grid; kept
    // when the reduction grows, then the sweeps refine locally.
    let total = |b: &[f64], p: &[f64]| {
        let (fb, ff) = sums(stats, b, p);
        reduction(fb, ff).1
    };
    let refit = |b: &[f64], p: &mut Vec<f64>, moved: &[usize]| {
        for _ in 0..2 {
            for &k in moved {
                let (_, _, ph) = best_for_unit(stats, b, p, k, &[b[k]], &phase32);
                let fine: Vec<f64> = (-8..=8).map(|i| ph + i as f64 / 256.0).collect();
                let (_, _, ph) = best_for_unit(stats, b, p, k, &[b[k]], &fine);
                p[k] = ph - ph.floor();
            }
        }
    };
    let mut score = total(&beats, &phases);
    for _round in 0..4 {
        let mut improved = false;
        let mut moves: Vec<Vec<(usize, usize)>> = (0..units).map(|k| vec![(k, k)]).collect();
        for i in 0..units {
            for j in i + 1..units {
                moves.push(vec![(i, j), (j, i)]);
            }
        }
        for mv in moves {
            let mut b = beats.clone();
            let mut p = phases.clone();
            for &(to, from) in &mv {
                b[to] = -beats[from];
            }
            let moved: Vec<usize> = mv.iter().map(|m| m.0).collect();
            refit(&b, &mut p, &moved);
            let sc = total(&b, &p);
            if sc > score * (1.0 + 1e-9) {
                beats = b;
                phases = p;
                score = sc;
                improved = true;
            }
        }
        if !improved {
            break;
        }
        for k in 0..units {
            let fine_b: Vec<f64> = (-8..=8).map(|i| beats[k] + i as f64 * step / 8.0).collect();
            let fine_p: Vec<f64> = (-8..=8).map(|i| phases[k] + i as f64 / 256.0).collect();
            let (sc, s, ph) = best_for_unit(stats, &beats, &phases, k, &fine_b, &fine_p);
            if sc > score {
                beats[k] = s;
                phases[k] = ph - ph.floor();
                score = sc;
            }
        }
    }
    (beats, phases, score)
}

/// Tracks the phases per block of [`BLOCK`] samples (centres every `BLOCK/2`) by the same
/// cost, each unit on a local grid of ±1/8 cycle around the previous block's (step 1/128,
/// then ±1/128 in steps of 1/2048 and ±1/2048 in steps of 1/32768 about the winner); blocks with
/// fewer than `BLOCK/10` informative samples are bridged.
pub fn track_phases(stats: &[SampleStats], beats: &[f64], start: &[f64]) -> PhaseTrack {
    let u = beats.len();
    if stats.is_empty() {
        return PhaseTrack {
            at: vec![0.0],
            phase: start.iter().map(|p| vec![*p]).collect(),
        };
    }
    let first = stats[0].n;
    let last = stats[stats.len() - 1].n;
    let half = BLOCK as f64 / 2.0;
    let mut at = Vec::new();
    let mut phase = vec![Vec::new(); u];
    let mut cur = start.to_vec();
    let mut c = first + half;
    while c < last + half {
        let lo = stats.partition_point(|s| s.n < c - half);
        let hi = stats.partition_point(|s| s.n < c + half);
        if hi - lo >= BLOCK / 10 {
            // The local grid of 1/128 cycle, then two finer grids about each winner (1/2048,
            // 1/32768 cycle): the grid step alone, whose rounding error is 1/(128·√12) =
            // 2.3·10⁻³ cycle RMS, was as large as the statistical error of a block's phase on
            // the simulated arrays (2–4·10⁻³ cycle).
            for (grid_step, sweeps) in [(1.0 / 128.0, 2), (1.0 / 2048.0, 2), (1.0 / 32768.0, 1)] {
                for _ in 0..sweeps {
                    for k in 0..u {
                        let grid: Vec<f64> =
                            (-16..=16).map(|i| cur[k] + i as f64 * grid_step).collect();
                        let (_, _, ph) =
                            best_for_unit(&stats[lo..hi], beats, &cur, k, &[beats[k]], &grid);
                        cur[k] = ph;
                    }
                }
            }
            at.push(c);
            for k in 0..u {
                phase[k].push(cur[k]);
            }
        }
        c += half;
    }
    if at.is_empty() {
        return PhaseTrack {
            at: vec![0.0],
            phase: start.iter().map(|p| vec![*p]).collect(),
        };
    }
    PhaseTrack { at, phase }
}

/// The clocks from the accelerometers alone (module doc) on calibrated outputs `p` with the
/// no-timing `Ω` per sample; `index` is the host sample number of each row and `dt` the host
/// period (s). `held`: the units' clock period, held (with no 1-σ of its own, as the window
/// patterns' route holds it unless asked to fit it); `None` fits it by the closed form on the
/// tracked phases, whose rates from central differences of the host-rate record bias it by
/// about `(ωΔt)²/6` (1 % at 2.5 Hz and 62.5 Hz).
pub fn estimate_clocks_ls(
    model: &ArrayModel,
    p: &[Vec<f64>],
    omega: &[Vec3],
    index: &[f64],
    dt: f64,
    held: Option<f64>,
) -> Result<ClockFit, ArrayError> {
    let u = model.units;
    if u < 2 {
        return Err(ArrayError::Degenerate(
            "one unit: relative sampling offsets need at least two units".into(),
        ));
    }
    let stats = sample_statistics(model, p, omega, index, dt);
    if stats.len() < 200 {
        return Err(ArrayError::Input(format!(
            "{} moving samples with a timing signal: too few to estimate the clocks",
            stats.len()
        )));
    }
    // Start: the strongest peak of the periodogram of each unit's least-squares offsets
    // F⁺b (the offsets themselves, not their squares: scale and sign are known here).
    let span = stats[stats.len() - 1].n - stats[0].n;
    let df = 0.25 / span.max(1.0);
    let nf = (MAX_BEAT / df) as usize;
    // `F = C F_n C` has the null vector 1 (a common offset is a common σ̇_L): the minimum-norm
    // solution is the one on the centred subspace `x = B y`, by Householder QR of `F B`.
    // (nalgebra's SVD of F recomposed it only to 6.7e-4 on some samples: module `lsq`.)
    let centred = centred_basis(u);
    let offs: Vec<(f64, Vec<f64>)> = stats
        .iter()
        .map(|s| {
            let fm = DMatrix::from_row_slice(u, u, &s.f);
            let b = DVector::from_column_slice(&s.b);
            let x = &centred * LeastSquares::new(&(&fm * &centred), 1e-9).solve(&b);
            (s.n, x.iter().copied().collect())
        })
        .collect();
    let start: Vec<f64> = (0..u)
        .map(|k| {
            let mut best = (0.0, 0.0);
            for i in 1..nf {
                let f = i as f64 * df;
                let (mut re, mut im) = (0.0, 0.0);
                for (n, x) in &offs {
                    let a = std::f64::consts::TAU * f * n;
                    re += x[k] * a.cos();
                    im += x[k] * a.sin();
                }
                if re * re + im * im > best.1 {
                    best = (f, re * re + im * im);
                }
            }
            best.0
        })
        .collect();
    let (beats, phases, score) = fit_clocks(&stats, &start);
    let track = track_phases(&stats, &beats, &phases);
    // The period from the closed form on the tracked phases.
    let (mut fb, mut ff) = (0.0, 0.0);
    let mut f = vec![0.0; u];
    for s in &stats {
        for v in 0..u {
            let x = track.phase(v, s.n) + beats[v] * s.n;
            f[v] = x - x.floor();
        }
        for r in 0..u {
            fb += f[r] * s.b[r];
            ff += f[r] * (0..u).map(|c| s.f[r * u + c] * f[c]).sum::<f64>();
        }
    }
    let (t_samples, _) = reduction(fb, ff);
    // 1-σ of T from the curvature of the cost in T (a χ² when weighted): 1/√ΣfᵀFf.
    let (period, period_sigma) = match held {
        Some(t) => (t, 0.0),
        None => (t_samples * dt, dt / ff.max(1e-300).sqrt()),
    };
    let clocks: Vec<ClockModel> = (0..u)
        .map(|k| ClockModel {
            period,
            beat: beats[k],
            phase: track.phase(k, 0.0),
        })
        .collect();
    Ok(ClockFit {
        clocks,
        track,
        beat_sigma: vec![0.25 / span.max(1.0); u],
        period_sigma,
        // Relative to the no-timing cost: the timing cost explained per informative sample.
        cost: (0.0, -score / stats.len() as f64),
        margin: None,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::sim;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A simulated record with its no-timing solution (shared with `timing`'s tests).
    pub(crate) struct Clocked {
        pub(crate) truth: sim::SimArray,
        pub(crate) model: ArrayModel,
        pub(crate) p: Vec<Vec<f64>>,
        pub(crate) omega: Vec<Vec3>,
        pub(crate) ang_accel: Vec<Vec3>,
        pub(crate) index: Vec<f64>,
    }

    impl Clocked {
        /// `p`, `omega` and `ang_accel` each perturbed by up to 10⁻¹² relative (a change at
        /// the rounding level, like an upstream solver's), drawn from `seed` in that order.
        pub(crate) fn perturbed(&self, seed: u64) -> (Vec<Vec<f64>>, Vec<Vec3>, Vec<Vec3>) {
            self.perturbed_by(seed, 1e-12)
        }

        /// [`Clocked::perturbed`] by up to `size` relative (the same draws scaled).
        pub(crate) fn perturbed_by(
            &self,
            seed: u64,
            size: f64,
        ) -> (Vec<Vec<f64>>, Vec<Vec3>, Vec<Vec3>) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
            let mut shake = |v: f64| v * (1.0 + size * rng.random_range(-1.0..1.0));
            let p: Vec<Vec<f64>> = self
                .p
                .iter()
                .map(|r| r.iter().map(|v| shake(*v)).collect())
                .collect();
            let omega: Vec<Vec3> = self.omega.iter().map(|w| w.map(&mut shake)).collect();
            let ang_accel: Vec<Vec3> = self.ang_accel.iter().map(|w| w.map(&mut shake)).collect();
            (p, omega, ang_accel)
        }
    }

    /// A simulated MIMU4444BT-like array (8 triads in pairs at the same x, y) on its own
    /// 1-kHz clocks read every 16 ms, tumbling as hard as the recording (true gains and
    /// positions given), with the default no-timing reconstruction.
    pub(crate) fn clocked_record(seed: u64, samples: usize) -> Clocked {
        clocked_record_with(seed, samples, 0.03)
    }

    /// [`clocked_record`] with accelerometer noise `noise` (m/s²).
    pub(crate) fn clocked_record_with(seed: u64, samples: usize, noise: f64) -> Clocked {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut truth = sim::random_truth(&sim::mimu_array(noise), 0.0, true, &mut rng);
        truth.position = sim::positions(&truth.nominal);
        let (profile, w0) = sim::violent(seed);
        let rec = sim::simulate(&truth, &profile, w0, samples, 0.016, &mut rng);
        let a = sim::with_true_instrument(&truth);
        let base = crate::estimator::reconstruct_record(
            &a,
            &rec.t,
            &rec.rows,
            &crate::estimator::Timing::None,
            &crate::estimator::RecordOptions::default(),
        )
        .unwrap();
        let model = ArrayModel::new(&a, None).unwrap();
        Clocked {
            p: rec.rows.iter().map(|y| model.calibrate(y)).collect(),
            omega: base.motion.iter().map(|m| m.ang_rate).collect(),
            ang_accel: base.motion.iter().map(|m| m.ang_accel).collect(),
            index: crate::estimator::host_index(&rec.t),
            truth,
            model,
        }
    }

    /// Independent route: the simulation reads the exact field at each unit's own sampling
    /// instant (no first-order model). Beats within the fit's resolution (a quarter cycle
    /// over the record), the global sign and the period (to 3 %: the rates of the timing
    /// columns come from central differences of a 62.5-Hz record, which bias their scale by
    /// (ωΔt)²/6 ≈ 1 % at 2.5 Hz) from the accelerometers alone, on every one of the fixed
    /// draws 1 ..= 4 (the first seeds, none left out: the resolution is a bound every draw
    /// must meet, not a statistic).
    #[test]
    fn signed_beats_phases_and_period_are_recovered_and_do_not_flip_on_rounding() {
        for seed in 1..=4 {
            beats_of_one_draw(seed);
        }
    }

    fn beats_of_one_draw(seed: u64) {
        let c = clocked_record(seed, 1500);
        let fit = estimate_clocks_ls(&c.model, &c.p, &c.omega, &c.index, 0.016, None).unwrap();
        let truth = c.truth.clocks.as_ref().unwrap();
        let resolution = 0.25 / c.index[c.index.len() - 1];
        if std::env::var("CLKDEBUG").is_ok() {
            let tb: Vec<f64> = truth.iter().map(|c| c.beat).collect();
            let fb: Vec<f64> = fit.clocks.iter().map(|c| c.beat).collect();
            let tp: Vec<f64> = truth.iter().map(|c| c.phase).collect();
            let fp: Vec<f64> = fit.clocks.iter().map(|c| c.phase).collect();
            let st = sample_statistics(&c.model, &c.p, &c.omega, &c.index, 0.016);
            let (a, b) = sums(&st, &tb, &tp);
            let (a2, b2) = sums(&st, &fb, &fp);
            eprintln!(
                "truth {tb:.4?}\nfit   {fb:.4?}\nreduction truth {:?} fit {:?}",
                reduction(a, b),
                reduction(a2, b2)
            );
        }
        for (k, (f, t)) in fit.clocks.iter().zip(truth).enumerate() {
            assert!(
                (f.beat - t.beat).abs() < resolution,
                "seed {seed}, unit {k}: beat {} against {}",
                f.beat,
                t.beat
            );
        }
        let period = fit.clocks[0].period;
        assert!(
            (period / 1e-3 - 1.0).abs() < 0.03,
            "seed {seed}: period {period}"
        );
        // The beats are decisions among local maxima of the cost: a perturbation of the input
        // at the rounding level (1e-12 relative, like a change of an upstream solver's
        // rounding) must leave them where they were, to far below the resolution.
        let (p2, omega2, _) = c.perturbed(seed);
        let fit2 = estimate_clocks_ls(&c.model, &p2, &omega2, &c.index, 0.016, None).unwrap();
        for (k, (a, b)) in fit.clocks.iter().zip(&fit2.clocks).enumerate() {
            assert!(
                (a.beat - b.beat).abs() < 1e-3 * resolution,
                "seed {seed}, unit {k}: beat {} became {}",
                a.beat,
                b.beat
            );
        }
        // A held period is the one given, with no 1-σ; beats and phases do not depend on it
        // (the closed form's scale is profiled out of their search).
        let held =
            estimate_clocks_ls(&c.model, &c.p, &c.omega, &c.index, 0.016, Some(1.1e-3)).unwrap();
        assert_eq!(held.period_sigma, 0.0);
        for (a, b) in fit.clocks.iter().zip(&held.clocks) {
            assert_eq!(b.period, 1.1e-3);
            assert_eq!((a.beat, a.phase), (b.beat, b.phase));
        }
    }
}
