//! The sample's own fit: where an estimate of the filter or the smoother contradicts the sample
//! it belongs to beyond that sample's noise, the sample's least-squares minimum nearest the
//! estimate replaces it.
//!
//! # Why
//! Without given noise levels the filter's variance `λ` comes from the innovations, which hold
//! the process model's misfit as well as the outputs' noise. On noise-free outputs of a motion
//! the white-jerk model does not describe (the paper's blocks of `Ω̇` sampled at 0.1 s), `λ`
//! is the misfit's, about 10⁹ times the rounding level, and where the sample carries little on
//! `Ω` the posterior keeps an error the data could settle: at rest (`Ω = 0`) the outputs
//! depend on `Ω` only quadratically, and `|ΔΩ| = 2·10⁻⁵ rad/s` moves them by `|R|·|ΔΩ|²`, below
//! that `λ` but 10⁵ times above rounding.
//!
//! # The noise of the per-sample fit
//! For `N ≥ 10` the projected model `z = G Ω̇ + h(Ω) + v` has `m = N − 3 > 6` equations for the
//! six unknowns of a sample, so the residual `r* = min ‖z − G Ω̇ − h(Ω)‖²` of each sample alone
//! measures the noise with no process model: `r*/λ_fit ~ χ²_{m−6}`. [`fit_lambda`] takes the
//! median of `r*` over up to [`FIT_SAMPLES`] accepted samples of the tuning window (each
//! refined from its filtered state) over the median of `χ²_{m−6}`, at least
//! [`ROUNDING_FLOOR`] of the mean squared projected output (the rounding of the outputs).
//! With `N = 9` a sample fits any state exactly and there is no such measure. There the rule
//! acts when the filtered states fit their samples to [`NOISE_FREE_RATIO`] of the filter's
//! noise variance, or else when the likelihood says the outputs are noise-free: the window's
//! `−2 log L` in the limit of vanishing noise, each sample at its exact fit
//! ([`vanishing_noise_score`]), is below the tuned model's. `λ_fit` is then the rounding level.
//!
//! # The rule
//! An updated (not gate-rejected) estimate `x` whose residual `r(x)` on its own sample exceeds
//! the gate at `λ_fit` (`m + 10√(2m) + 20` times it, as the innovation gate; on noise-free
//! outputs `λ_fit` scaled to the sample's own size, [`sample_lambda`]) is refined on that
//! sample alone, from `x`, by damped Gauss–Newton with `Ω̇` re-solved at each trial `Ω`
//! (variable projection: the outputs are linear in `Ω̇`; [`nearest_fit`]) to `x*`. `x*` replaces `x`
//! when it fits within the gate itself (a sample that nothing fits, a shock, keeps the
//! filter's estimate), improves on `x` by more than the gate, and is not a choice of sign: the
//! outputs are even in `Ω`, so `−Ω*` fits as well, and `x*` must be clearly nearer `x` (by half)
//! than its mirror, or nearer zero than `x` (at rest the two coincide). On exact outputs it
//! makes the estimate exact wherever the sample decides it. The reported 1-σ stay the
//! estimator's.
//!
//! Which of its exact fits a sample takes: the one nearest the estimate, unless the sample's
//! exact fit reached from its neighbour's track (the adjacent output, by the trapezoid with
//! each fit's own `Ω̇`) agrees with that neighbour at most half as badly
//! ([`nearer_the_neighbour`]; also where the estimate fits its sample already); not on layouts
//! with a rate line ([`rate_line`]), whose fits lie on lines.
//!
//! The rule acts only on noise-free outputs: where `λ_fit` is below [`NOISE_FREE_RATIO`] of the
//! filter's variance (the engine's `fit_settles`). Under noise with a fitting model `r(x) −
//! r(x*)` is of the order of `λ_fit` times the six unknowns and the rule would act on about
//! one sample in 10⁹; under noise with a model that misfits it acts often and harms: with a
//! jerk density given too small (`--jerk 0.01` on a noisy N = 12 record of the paper's motion,
//! σ = 0.01 m/s², 12 000 samples) it set 453 estimates to their samples' fits, whose mean
//! `|ΔΩ|²` was 0.012 rad²/s² against 1.0e-4 of the estimates they replaced (the smoother's
//! `Ω̇` lagged the steps and failed the gate; the per-sample `Ω` is noisy along its weak
//! directions), and the record's went from 1.9e-5 to 4.7e-4.

use kinematics::Vec3;

use super::core::gate;
use super::linalg::Chol6;
use super::model::{Mat6, Scaled, Vec6};

/// Most damped Gauss–Newton steps of [`nearest_fit`]: at `Ω = 0` the residual is quadratic in
/// `Ω` and each step halves the error, so 60 reach 10⁻¹⁸ of the start's.
const FIT_ITERATIONS: usize = 60;
/// Samples of the tuning window refined for [`fit_lambda`] (evenly spaced).
pub(crate) const FIT_SAMPLES: usize = 1000;
/// `λ_fit` is at least this fraction of the mean squared projected output per equation: a
/// noise amplitude of 10⁻¹⁵ of the outputs' RMS, a few times their rounding.
pub(crate) const ROUNDING_FLOOR: f64 = 1e-30;

/// With six equations (N = 9) the rule acts only when the median residual of the filtered states
/// on their samples is below this fraction of the filter's noise variance: noise-free outputs
/// whose `λ` is the process model's misfit (10⁻¹⁰ of it on the paper's motion), never noisy
/// ones (a fraction of order one).
pub(crate) const NOISE_FREE_RATIO: f64 = 1e-6;

/// The least-squares minimum of one sample's residual `‖z − h(x)‖²` nearest `x0` (damped
/// Gauss–Newton from `x0`, `Ω̇` set to its least-squares value at each trial `Ω`, each step
/// accepted only when it lowers the residual), with that residual. Returns `x0` and its residual when no step lowers it.
pub(crate) fn nearest_fit(sc: &Scaled, z: &[f64], x0: &Vec6) -> (Vec6, f64) {
    let (mut jtj, mut jtr) = (Mat6::zeros(), Vec6::zeros());
    let (mut jtj1, mut jtr1) = (Mat6::zeros(), Vec6::zeros());
    let mut x = *x0;
    let mut rr = sc.linearise(z, &x, &mut jtj, &mut jtr);
    let mut mu = FIRST_DAMPING;
    for _ in 0..FIT_ITERATIONS {
        if rr == 0.0 {
            break;
        }
        // Also a non-finite state stops here.
        let Some(dmax) = largest_diagonal(&jtj) else {
            break;
        };
        let Some((step, next)) = trial_step(sc, z, &x, &jtj, &jtr, mu, dmax) else {
            mu *= 10.0;
            continue;
        };
        let r1 = sc.linearise(z, &next, &mut jtj1, &mut jtr1);
        if r1 < rr && r1.is_finite() {
            let small = step.norm() <= 1e-15 * next.norm().max(1.0);
            x = next;
            rr = r1;
            std::mem::swap(&mut jtj, &mut jtj1);
            std::mem::swap(&mut jtr, &mut jtr1);
            mu = (mu / 10.0).max(1e-15);
            if small {
                break;
            }
        } else {
            // A step at the rounding level of `x` that does not lower the residual: `x` is the
            // minimum to rounding, and more damping only shortens the step (without this stop
            // a converged fit took 23 more linearisations, raising `mu` to 1e8: 41 % of the
            // instructions of the default on an exact 100 000-sample record).
            if step.norm() <= 1e-12 * x.norm().max(1.0) {
                break;
            }
            mu *= 10.0;
            if mu > 1e8 {
                break;
            }
        }
    }
    (x, rr)
}

/// The damping of [`nearest_fit`]'s first step.
const FIRST_DAMPING: f64 = 1e-12;

/// The largest diagonal entry of `JᵀJ`; `None` when it is not positive (or NaN: a
/// non-finite state), where no step can be scaled.
fn largest_diagonal(jtj: &Mat6) -> Option<f64> {
    let dmax = (0..6).map(|i| jtj[(i, i)]).fold(0.0, f64::max);
    (dmax > 0.0).then_some(dmax)
}

/// One trial step of [`nearest_fit`] from `x` with `JᵀJ`, `Jᵀr` there at damping `mu`:
/// `(step, x + step)` with the trial point's `Ω̇` re-solved; `None` where the damped normal
/// matrix does not factor.
fn trial_step(
    sc: &Scaled,
    z: &[f64],
    x: &Vec6,
    jtj: &Mat6,
    jtr: &Vec6,
    mu: f64,
    dmax: f64,
) -> Option<(Vec6, Vec6)> {
    let mut a = *jtj;
    for i in 0..6 {
        // Marquardt's scaling, floored so that the column of a vanishing `∂h/∂Ω` (at rest)
        // still damps.
        a[(i, i)] += mu * jtj[(i, i)].max(1e-12 * dmax);
    }
    let step = Chol6::new(&a)?.solve(jtr);
    let mut next = x + step;
    // `Ω̇` enters linearly: at the trial `Ω` it takes its least-squares value (variable
    // projection; the joint step's `Ω` part is already the projected problem's step). At
    // rest the joint step alone fails: there `∂h/∂Ω` vanishes, the step halves `Ω` and
    // keeps the `Ω̇` that absorbed `h(Ω)`'s part along `G`, and where that part is most of
    // `h(Ω)` the residual rises; Marquardt's damping then crawled (N = 10 at 0.1 s: 1e-5
    // rad/s to 4e-6 in 60 steps). With `Ω̇` re-solved each step quarters the residual.
    let w_next = Vec3::new(next[0], next[1], next[2]);
    if let Some(b) = sc.best_rate_change(z, &w_next) {
        next.fixed_rows_mut::<3>(3).copy_from(&b);
    }
    Some((step, next))
}

/// The first trial step of [`nearest_fit`] from `x0`, whether or not it lowers the residual;
/// `None` where it cannot be taken.
fn first_step(sc: &Scaled, z: &[f64], x0: &Vec6) -> Option<Vec6> {
    let (mut jtj, mut jtr) = (Mat6::zeros(), Vec6::zeros());
    sc.linearise(z, x0, &mut jtj, &mut jtr);
    let dmax = largest_diagonal(&jtj)?;
    trial_step(sc, z, x0, &jtj, &jtr, FIRST_DAMPING, dmax).map(|(_, next)| next)
}

/// [`nearest_fit`] from `x`, its rate mirrored where the mirror `−Ω*` (which fits as well:
/// the outputs are even in `Ω`) is the nearer `x` (a fit reached across zero).
fn nearest_fit_or_mirror(sc: &Scaled, z: &[f64], x: &Vec6) -> (Vec6, f64) {
    let (mut xs, rs) = nearest_fit(sc, z, x);
    let w = Vec3::new(x[0], x[1], x[2]);
    let ws = Vec3::new(xs[0], xs[1], xs[2]);
    if (w + ws).norm() < (w - ws).norm() {
        xs.fixed_rows_mut::<3>(0).copy_from(&-ws);
    }
    (xs, rs)
}

/// The median of χ² with `k ≥ 1` degrees of freedom (Wilson–Hilferty; exact for `k = 1`).
pub(crate) fn chi2_median(k: usize) -> f64 {
    if k == 1 {
        return super::MEDIAN_CHI2_1;
    }
    let k = k as f64;
    k * (1.0 - 2.0 / (9.0 * k)).powi(3)
}

/// `λ_fit` (module doc) from `(z, x)` pairs of accepted samples (projected outputs and the
/// filtered state) with `m` equations each, given the filter's noise variance `lambda`;
/// `None` for `m < 6`, fewer than 20 samples, or (for `m = 6`) outputs that are not noise-free.
pub(crate) fn fit_lambda<'a>(
    sc: &Scaled,
    m: usize,
    lambda: f64,
    samples: impl Iterator<Item = (&'a [f64], Vec6)>,
) -> Option<f64> {
    if m < 6 {
        return None;
    }
    let mut r = Vec::new();
    let mut zz = 0.0;
    for (z, x) in samples {
        zz += z.iter().map(|v| v * v).sum::<f64>();
        r.push(if m > 6 {
            nearest_fit(sc, z, &x).1
        } else {
            sc.residual(z, &x)
        });
    }
    if r.len() < 20 {
        return None;
    }
    let floor = ROUNDING_FLOOR * zz / (r.len() * m) as f64;
    let mid = r.len() / 2;
    let (_, med, _) = r.select_nth_unstable_by(mid, f64::total_cmp);
    if m > 6 {
        return Some(
            (*med / chi2_median(m - 6))
                .max(floor)
                .max(f64::MIN_POSITIVE),
        );
    }
    // Six equations: the filtered states' own residuals, which noise keeps near `λ` (the prior
    // pulls every state off its sample's exact fit) and only noise-free outputs bring down to
    // the rounding.
    (*med <= NOISE_FREE_RATIO * lambda).then(|| med.max(floor).max(f64::MIN_POSITIVE))
}

/// A fit leaves at most this fraction of its sample's squared projected outputs (plus
/// [`EXACT_FLOOR`] times the rounding level) to be an exact fit: a noise amplitude of 10⁻¹⁰ of
/// the outputs, far above their rounding (10⁻¹⁵) and far below any sensor's noise.
const EXACT_FIT: f64 = 1e-20;
/// The residual allowed besides [`EXACT_FIT`], in units of the window's rounding level
/// `λ₀` ([`vanishing_noise_score`]): a sample at rest, whose outputs vanish, has an exact fit
/// to the rounding of the others.
const EXACT_FLOOR: f64 = 1e6;

/// One sample's exact fit for [`vanishing_noise_score`]: the least-squares minimum of the
/// projected outputs `z` nearest the state `x` ([`nearest_fit`], its mirror when that is the
/// nearer), with `JᵀJ` there, when its residual is at most [`EXACT_FIT`] of `|z|²` plus
/// [`EXACT_FLOOR`]` λ₀`.
pub(crate) fn exact_fit(sc: &Scaled, z: &[f64], x: &Vec6, lambda0: f64) -> Option<(Vec6, Mat6)> {
    let (xs, rs) = nearest_fit_or_mirror(sc, z, x);
    let size: f64 = z.iter().map(|v| v * v).sum();
    // A NaN residual is no fit either.
    let fits = rs <= EXACT_FIT * size + EXACT_FLOOR * lambda0;
    if !fits || !xs.iter().all(|v| v.is_finite()) {
        return None;
    }
    let (mut jtj, mut jtr) = (Mat6::zeros(), Vec6::zeros());
    sc.linearise(z, &xs, &mut jtj, &mut jtr);
    Some((xs, jtj))
}

/// Eigenvalues of a sample's `P^{1/2} JᵀJ P^{1/2}` below this fraction of its largest are
/// below the rounding of `JᵀJ` itself (entries of relative error ~10⁻¹⁶) and count at this
/// level in [`vanishing_noise_score`]'s determinant.
const RESOLVED: f64 = 1e-13;

/// `−2 log L` of a window of samples with six equations each in the limit of vanishing noise,
/// given the first: `fits` holds each sample's time, exact fit `x*` (scaled state, time unit
/// `tau`) and `JᵀJ` there ([`exact_fit`]); `lambda0` is the rounding level of the outputs
/// ([`ROUNDING_FLOOR`] of their mean square per equation). `None` with fewer than 20 samples
/// or times not increasing.
///
/// With six equations a sample's outputs `z = h(x)` fix its state up to finitely many exact
/// fits, so as the noise variance `λ → 0` at a fixed jerk density `q` the density of `z_k`
/// given the samples before tends to that of the state at its fit through the change of
/// variables: `N(x*_k; F x*_{k−1}, qQ) / |det J(x*_k)|`, `Q` the white-jerk covariance of one
/// step at unit density, `[[dt³/3, τdt²/2], [τdt²/2, τ²dt]] ⊗ I₃` on `(Ω, τΩ̇)`. Its `−2 log`
/// summed over the window is `Σ dᵀ(qQ)⁻¹d + log det(J qQ Jᵀ)` with `d = x*_k − F x*_{k−1}`,
/// least at `q̂ = Σ dᵀQ⁻¹d / 6(K − 1)` (the determinant is `q⁶ det(JQJᵀ)`), and is taken
/// there. It is the tuning's score (`run_score`: the same projected outputs, the same
/// `2π`-free convention, whose determinant is that of `λI + J P̄ Jᵀ`) at the boundary `λ = 0`
/// of its grid. The limit is not uniform where `J` is singular (at rest `∂h/∂Ω` vanishes; the
/// 3-2-2-2 arrangement does not see `Ω_z` where `Ω_x = Ω_y = 0`): there the determinant is that
/// of `λ₀ I + J(qQ)Jᵀ`, computed as `Π (μ_i + λ₀)` over the eigenvalues `μ_i` of `L ᵀJᵀJ L`
/// (`qQ = L Lᵀ`, the same nonzero eigenvalues as `J qQ Jᵀ`), each at least [`RESOLVED`] of the
/// largest: an eigenvalue below that is the rounding of `JᵀJ`, not the sample's.
pub(crate) fn vanishing_noise_score(
    tau: f64,
    lambda0: f64,
    fits: &[(f64, Vec6, Mat6)],
) -> Option<f64> {
    let k = fits.len();
    if k < 20 {
        return None;
    }
    // Per transition: the quadratic form of `d` in `Q⁻¹`, `[[q22, −q12], [−q12, q11]] /
    // (q11 q22 − q12²)` on each axis, and the Cholesky factor of `Q`'s 2×2 block.
    let mut quad = 0.0;
    let mut factors = Vec::with_capacity(k - 1);
    for p in fits.windows(2) {
        let dt = p[1].0 - p[0].0;
        if dt.is_nan() || dt <= 0.0 {
            return None;
        }
        let u = dt / tau;
        let (q11, q12, q22) = (dt * dt * dt / 3.0, tau * dt * dt / 2.0, tau * tau * dt);
        let det = q11 * q22 - q12 * q12;
        let (x0, x1) = (&p[0].1, &p[1].1);
        for i in 0..3 {
            let a = x1[i] - (x0[i] + u * x0[i + 3]);
            let c = x1[i + 3] - x0[i + 3];
            quad += (q22 * a * a - 2.0 * q12 * a * c + q11 * c * c) / det;
        }
        let l11 = q11.sqrt();
        let l21 = q12 / l11;
        let l22 = (q22 - l21 * l21).max(0.0).sqrt();
        factors.push((l11, l21, l22));
    }
    let n = (6 * (k - 1)) as f64;
    let q = (quad / n).max(f64::MIN_POSITIVE);
    let sq = q.sqrt();
    let mut logdet = 0.0;
    for ((_, _, jtj), (l11, l21, l22)) in fits[1..].iter().zip(factors) {
        // `L` of `qQ`: on axis `i` rows `(Ω_i, τΩ̇_i)` get `√q [[l11, 0], [l21, l22]]`.
        let mut l = Mat6::zeros();
        for i in 0..3 {
            l[(i, i)] = sq * l11;
            l[(i + 3, i)] = sq * l21;
            l[(i + 3, i + 3)] = sq * l22;
        }
        let b = l.transpose() * jtj * l;
        let b = (b + b.transpose()) * 0.5;
        let mu = b.symmetric_eigenvalues();
        let top = mu.iter().copied().fold(0.0, f64::max);
        if !top.is_finite() {
            return None;
        }
        let floor = RESOLVED * top;
        logdet += mu
            .iter()
            .map(|&m| (m.max(floor) + lambda0).ln())
            .sum::<f64>();
    }
    let score = quad / q + logdet;
    score.is_finite().then_some(score)
}

/// Directions tried by [`rate_line`]: points of a Fibonacci lattice on the half sphere (the
/// outputs are even in `Ω`), besides the axes and the face and body diagonals.
const LINE_DIRECTIONS: usize = 2000;

/// A direction `v` along which rates are not seen by the outputs beyond what `Ω̇` absorbs:
/// `min_b ‖G b + h(v)‖²` (the residual of zero projected outputs at the rate `v`) at most
/// 10⁻¹⁶ of its largest value over the directions tried. Then `Ω = c v` fits the outputs of
/// rest for every `c` (`h(cv) = c² h(v)`, and `Ω̇` takes `c²` times the value at `v`), and a
/// sample near that line has a line of exact fits, not isolated ones: the 3-2-2-2
/// arrangement, whose outputs hold the products `ω_iω_j` and not the squares, has the three
/// axes. (Any line of fits `Ω* + t v` needs such a `v`: its `t²` term is `h(v)`.) Tried on the
/// axes, the face and body diagonals and [`LINE_DIRECTIONS`] lattice points; a layout whose
/// line lies elsewhere (no designed arrangement known here) is not found.
pub(crate) fn rate_line(sc: &Scaled) -> Option<Vec3> {
    let zero = vec![0.0; sc.g.len()];
    let f = |v: &Vec3| -> Option<f64> {
        let b = sc.best_rate_change(&zero, v)?;
        Some(sc.residual(&zero, &Vec6::new(v.x, v.y, v.z, b.x, b.y, b.z)))
    };
    let mut dirs: Vec<Vec3> = Vec::with_capacity(LINE_DIRECTIONS + 13);
    for (x, y, z) in [
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
        (1.0, 1.0, 0.0),
        (1.0, -1.0, 0.0),
        (1.0, 0.0, 1.0),
        (1.0, 0.0, -1.0),
        (0.0, 1.0, 1.0),
        (0.0, 1.0, -1.0),
        (1.0, 1.0, 1.0),
        (1.0, 1.0, -1.0),
        (1.0, -1.0, 1.0),
        (-1.0, 1.0, 1.0),
    ] {
        dirs.push(Vec3::new(x, y, z).normalize());
    }
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for i in 0..LINE_DIRECTIONS {
        let z = (i as f64 + 0.5) / LINE_DIRECTIONS as f64;
        let r = (1.0 - z * z).sqrt();
        let a = golden * i as f64;
        dirs.push(Vec3::new(r * a.cos(), r * a.sin(), z));
    }
    let values: Vec<(Vec3, f64)> = dirs
        .into_iter()
        .filter_map(|v| f(&v).map(|r| (v, r)))
        .collect();
    let top = values.iter().map(|p| p.1).fold(0.0, f64::max);
    values
        .into_iter()
        .filter(|p| p.1 <= 1e-16 * top)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|p| p.0)
}

/// The size `|d|² + |z|²` of a sample's outputs (`d` the part along the directions, `z` the
/// projected outputs): what the rounding of its outputs scales with.
pub(crate) fn output_size(z: &[f64], d: &Vec3) -> f64 {
    d.norm_squared() + z.iter().map(|v| v * v).sum::<f64>()
}

/// [`sample_lambda`] scales `λ_fit` down to this fraction of itself at most: a sample 10⁻¹⁰
/// of the median in amplitude (the paper's motion at rest is 10⁻⁵ of it).
const SMALLEST_RATIO: f64 = 1e-20;

/// `λ_fit` for one sample of output size `size` ([`output_size`]), given the median size
/// `median_size` of the samples it was measured on (0: no scaling). On noise-free outputs the
/// residual of the per-sample fit is rounding, which scales with the outputs, so a sample
/// smaller than the median gets `λ_fit` in proportion (never more than `λ_fit`), and at least
/// [`ROUNDING_FLOOR`] of its own mean squared output. Noise does not shrink with the outputs:
/// the caller passes a median size only when `λ_fit` is below [`NOISE_FREE_RATIO`] of the
/// filter's variance. Why: the paper's motion at rest has outputs 10⁻⁵ of the moving samples'
/// (the fit's residual 10⁻³² m²/s⁴ against a median of 10⁻²⁷), and a smoothed estimate 1e-6
/// rad/s off at rest passed the gate at the median's level. The proportion stops at
/// [`SMALLEST_RATIO`]: a sample whose outputs vanish (at rest without gravity, simulated)
/// would otherwise need a fit exact to `f64::MIN_POSITIVE`, which no finite number of steps
/// reaches (from rest 6e-5 rad/s off the fit's residual went to 1e-57 of the outputs' scale,
/// and the estimate was kept).
pub(crate) fn sample_lambda(lambda_fit: f64, median_size: f64, size: f64, m: usize) -> f64 {
    let ratio = if median_size > 0.0 {
        (size / median_size).clamp(SMALLEST_RATIO, 1.0)
    } else {
        1.0
    };
    (lambda_fit * ratio)
        .max(ROUNDING_FLOOR * size / m as f64)
        .max(f64::MIN_POSITIVE)
}

/// What the rule of the module doc makes of a state ([`rule`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Rule {
    /// The state fits its sample within the gate: left as it is.
    Fits,
    /// The sample's own fit replaces the state.
    Settled(Vec6),
    /// Neither: the state does not fit, and no fit replaces it.
    Kept,
}

/// The rule of the module doc: `Some(x*)` when the sample's own fit replaces `x` (the engine
/// asks [`rule`], which also says whether `x` fits).
#[cfg(test)]
pub(crate) fn settle(sc: &Scaled, z: &[f64], x: &Vec6, lambda_fit: f64) -> Option<Vec6> {
    match rule(sc, z, x, lambda_fit) {
        Rule::Settled(xs) => Some(xs),
        Rule::Fits | Rule::Kept => None,
    }
}

/// The rule of the module doc on the state `x` of the sample `z`: whether `x` fits within the
/// gate at `lambda_fit`, else whether the sample's own fit replaces it.
pub(crate) fn rule(sc: &Scaled, z: &[f64], x: &Vec6, lambda_fit: f64) -> Rule {
    let g = gate(z.len()) * lambda_fit;
    let r = sc.residual(z, x);
    if r <= g {
        return Rule::Fits;
    }
    if r.is_nan() {
        return Rule::Kept;
    }
    let (xs, rs) = nearest_fit_or_mirror(sc, z, x);
    let w = Vec3::new(x[0], x[1], x[2]);
    let ws = Vec3::new(xs[0], xs[1], xs[2]);
    // `−Ω*` fits as well as `Ω*` (the outputs are even in `Ω`), and the nearer of the two to `x`
    // is taken; it replaces `x` only when it is clearly nearer `x` than its mirror, or nearer
    // zero than `x` (at rest, where the two coincide). A state near zero with a fit far from it
    // is left (its sign is not the sample's to decide).
    let unambiguous = ws.norm() <= 0.5 * w.norm() || (w - ws).norm() <= 0.5 * (w + ws).norm();
    if rs <= g
        && r - rs > g
        && unambiguous
        && xs.iter().all(|v| v.is_finite())
        && ws.norm() < super::core::OMEGA_LIMIT
    {
        Rule::Settled(xs)
    } else {
        Rule::Kept
    }
}

/// Rule 4's fit `xs` of `z`, or the sample's exact fit nearest the track of its neighbour
/// `nb` (the adjacent output, scaled, `u` time units away: after `xs` for the smoother's
/// backward pass, `u > 0`, before it for the filter) when that one agrees with the neighbour
/// by the trapezoid, `Ω_nb − Ω = u (τΩ̇_nb + τΩ̇)/2`, at most half as badly.
///
/// Why: at N = 9 a sample's outputs have several exact fits, and where the motion steps in
/// `Ω̇` between two samples the estimate can lie between two of them, so the fit nearest the
/// estimate can be the wrong one (the paper's motion at 1 s: sample 21, a second fit
/// 0.12–0.36 rad/s from the motion). Each fit carries its own `Ω̇`, and the trapezoid with the
/// neighbour's tells the fits apart where the white-jerk prediction, which uses the
/// neighbour's `Ω̇` alone, does not. The other fit is sought by [`nearest_fit`] from the rate
/// the trapezoid gives with `xs`'s `Ω̇`; it must fit within the gate at `lambda_fit`.
pub(crate) fn nearer_the_neighbour(
    sc: &Scaled,
    z: &[f64],
    xs: &Vec6,
    lambda_fit: f64,
    u: f64,
    nb: &Vec6,
) -> Vec6 {
    if u.is_nan() || u.abs() > NEIGHBOUR_STEPS || u == 0.0 {
        return *xs;
    }
    let mismatch = |x: &Vec6| -> f64 {
        (0..3)
            .map(|i| {
                let e = nb[i] - x[i] - u * 0.5 * (nb[i + 3] + x[i + 3]);
                e * e
            })
            .sum()
    };
    let mut start = *xs;
    for i in 0..3 {
        start[i] = nb[i] - u * 0.5 * (nb[i + 3] + xs[i + 3]);
    }
    // Where the first step from the trapezoid's rate lands ten times nearer `xs` than it
    // starts, Gauss–Newton is converging onto the fit in place, and the search would end
    // there: no other fit to weigh (on finely sampled records every sample; the search to
    // the end had cost a fifth of the default's instructions on an exact 100 000-sample
    // record).
    let d0 = (start - xs).norm();
    if first_step(sc, z, &start).is_some_and(|x1| (x1 - xs).norm() <= 0.1 * d0) {
        return *xs;
    }
    let (xa, ra) = nearest_fit(sc, z, &start);
    let g = gate(z.len()) * lambda_fit;
    let wa = Vec3::new(xa[0], xa[1], xa[2]);
    let other = (xa - xs).norm() > 1e-9 * (1.0 + xs.norm());
    if ra <= g
        && other
        && xa.iter().all(|v| v.is_finite())
        && wa.norm() < super::core::OMEGA_LIMIT
        && mismatch(&xa) < 0.25 * mismatch(xs)
    {
        xa
    } else {
        *xs
    }
}

/// [`nearer_the_neighbour`] looks at a neighbour at most this many time units away (a time
/// gap leaves the trapezoid meaningless).
const NEIGHBOUR_STEPS: f64 = 4.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kalman::model::Model;
    use kinematics::{Motion, Vec3};
    use rand::{RngExt, SeedableRng};

    /// The scaled model of a random layout and the projected outputs of `truth` (plus white
    /// noise of amplitude `sigma` on each raw output), with the scaled true state.
    fn sample(n: usize, seed: u64, truth: &Motion, sigma: f64) -> (Scaled, Vec<f64>, Vec6) {
        sample_drawn(n, seed, seed, truth, sigma)
    }

    /// [`sample`] with the noise drawn from its own seed.
    fn sample_drawn(
        n: usize,
        seed: u64,
        noise_seed: u64,
        truth: &Motion,
        sigma: f64,
    ) -> (Scaled, Vec<f64>, Vec6) {
        let tau = 0.01;
        let layout = simgen::random_layout(n, 0.3, seed);
        let model = Model::new(&layout, None).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(noise_seed);
        let y: Vec<f64> = layout
            .outputs(truth)
            .iter()
            .map(|v| v + sigma * (rng.random::<f64>() - 0.5) * 12f64.sqrt())
            .collect();
        let z = model.reduce(&y).z;
        let w = truth.ang_rate;
        let b = truth.ang_accel * tau;
        (
            Scaled::new(&model, tau),
            z,
            Vec6::new(w.x, w.y, w.z, b.x, b.y, b.z),
        )
    }

    fn motion(w: Vec3) -> Motion {
        Motion::new(Vec3::new(0.3, -1.0, 9.8), Vec3::new(2.0, -1.0, 0.5), w)
    }

    #[test]
    fn the_residual_alone_is_the_linearisation_s() {
        let (sc, z, x) = sample(11, 3, &motion(Vec3::new(1.0, 2.0, -0.5)), 0.01);
        let off = x + Vec6::new(0.1, -0.2, 0.05, 0.01, 0.0, -0.02);
        let (mut jtj, mut jtr) = (Mat6::zeros(), Vec6::zeros());
        let rr = sc.linearise(&z, &off, &mut jtj, &mut jtr);
        let r = sc.residual(&z, &off);
        assert!((r - rr).abs() <= 1e-14 * rr, "{r} against {rr}");
    }

    /// At rest the residual is quadratic in `Ω` and Gauss–Newton halves the error each step:
    /// from 2·10⁻⁵ rad/s off (what the smoother kept on the paper's motion at 0.1 s) the fit
    /// goes on until the quadratic term `|R|·|ΔΩ|²` reaches the rounding of outputs of
    /// 10 m/s² (10⁻¹⁵): `|ΔΩ| ≈ 10⁻⁷`, the best floating point allows at rest, within the
    /// "exact" of 10⁻⁶.
    #[test]
    fn the_nearest_fit_at_rest_is_the_rest() {
        for n in [9usize, 10, 16] {
            let (sc, z, x) = sample(n, 40 + n as u64, &motion(Vec3::zeros()), 0.0);
            let start = x + Vec6::new(1.9e-5, -3e-6, 8e-6, 1e-9, 0.0, 0.0);
            let (fit, r) = nearest_fit(&sc, &z, &start);
            let e = (fit - x).norm();
            assert!(e < 5e-7, "N = {n}: {e:e} off, residual {r:e}");
            // What `fit_lambda` measures on exact data: the rounding of the outputs (of the raw
            // outputs, 10 m/s² here, not of the projected ones), at least its floor.
            let floor = ROUNDING_FLOOR * z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64;
            let lf = sc.residual(&z, &x).max(floor);
            assert!(
                settle(&sc, &z, &start, lf).is_some(),
                "N = {n}: residual {:e} from {:e}, gate {:e}",
                r,
                sc.residual(&z, &start),
                gate(z.len()) * lf
            );
        }
    }

    /// At rest, from a rate `δ` off with the `Ω̇` that best absorbs `h(δ)` (what the filter
    /// holds there: the prior keeps `δ`, the data set `Ω̇`), in a direction where `h(δ)` lies
    /// almost in the span of `G` (the layout of the N = 10 record at 0.1 s where this was
    /// found; the filter's error sat where all but 6·10⁻⁴ of `h(δ)` was along `G`): the joint
    /// Gauss–Newton step halves `δ` and keeps `Ω̇`, the residual rises, and the damped steps
    /// crawled (1e-5 to 4e-6 rad/s in 60 steps there; from 1e-4 here, 1e-5 is left). With
    /// `Ω̇` re-solved at each trial rate every step quarters the residual, down to the rounding:
    /// in that direction only `√(1 − share)` of `|R||δ|²` shows, so outputs of 10 m/s² hold
    /// `δ` to about 2·10⁻⁷.
    #[test]
    fn the_nearest_fit_at_rest_re_solves_the_rate_change() {
        let (sc, z, x) = sample(10, 1038, &motion(Vec3::zeros()), 0.0);
        // The share of `h(d)` in the span of `G`.
        let share = |d: &Vec3| {
            let h: Vec<f64> = sc.a.iter().map(|a| d.dot(&(a * d))).collect();
            let hh: f64 = h.iter().map(|v| v * v).sum();
            let b = sc.best_rate_change(&h, &Vec3::zeros()).unwrap();
            let left: f64 = h
                .iter()
                .zip(&sc.g)
                .map(|(h, g)| (h - g.dot(&b)).powi(2))
                .sum();
            1.0 - left / hh
        };
        // The direction of largest share: the best of 500 drawn, then a random climb.
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let mut draw = |s: f64| {
            Vec3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            ) * s
        };
        let mut best = (0.0, Vec3::x());
        let mut step = 1.0;
        for k in 0..900 {
            let d = if k < 500 {
                draw(1.0).normalize()
            } else {
                (best.1 + draw(step)).normalize()
            };
            let v = share(&d);
            if v > best.0 {
                best = (v, d);
            } else if k >= 500 {
                step *= 0.97;
            }
            if k == 499 {
                step = 0.1;
            }
        }
        let (s, d) = best;
        assert!(s > 0.99, "share {s}");
        let w = d * 1e-4;
        let b = sc.best_rate_change(&z, &w).unwrap();
        let start = Vec6::new(w.x, w.y, w.z, b.x, b.y, b.z);
        let (fit, r) = nearest_fit(&sc, &z, &start);
        let e = (fit - x).norm();
        assert!(
            e < 1e-6,
            "share {s:.6}: {e:e} off, residual {r:e} from {:e}",
            sc.residual(&z, &start)
        );
    }

    /// Under noise the truth is not the fit, and the fit nearest it moves by about the noise's
    /// own error; the rule does not act on a state that fits within the noise (the truth, or
    /// the fit itself), and acts on one far off.
    #[test]
    fn the_rule_leaves_a_state_within_the_noise() {
        let sigma: f64 = 0.01;
        for seed in 0..20u64 {
            let (sc, z, x) = sample(12, 100 + seed, &motion(Vec3::new(3.0, -2.0, 1.0)), sigma);
            // The projection keeps unit weights: the noise variance of `z` is σ².
            let lambda = sigma * sigma;
            assert!(settle(&sc, &z, &x, lambda).is_none(), "seed {seed}");
            let (fit, _) = nearest_fit(&sc, &z, &x);
            assert!(settle(&sc, &z, &fit, lambda).is_none(), "seed {seed}");
            let far = x + Vec6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
            let back = settle(&sc, &z, &far, lambda).expect("far off");
            assert!(
                (back - fit).norm() < 1e-6,
                "seed {seed}: {:e}",
                (back - fit).norm()
            );
        }
    }

    /// A state near zero whose sample's fits are `±Ω*` far from it is not the sample's to sign:
    /// left. One near `Ω*` is set to it, and one near `−Ω*` to `−Ω*` (both fit exactly).
    #[test]
    fn the_rule_does_not_choose_a_sign() {
        let w = Vec3::new(0.0, 0.0, 0.005);
        let (sc, z, x) = sample(10, 61, &motion(w), 0.0);
        let lf = sc.residual(&z, &x).max(1e-40);
        let near_zero = x + Vec6::new(0.0, 0.0, -0.0051, 0.0, 0.0, 0.0);
        assert!(settle(&sc, &z, &near_zero, lf).is_none());
        let near = x + Vec6::new(1e-4, -2e-4, 3e-4, 0.0, 0.0, 0.0);
        let back = settle(&sc, &z, &near, lf).expect("near the truth");
        assert!((back - x).norm() < 1e-9, "{:e}", (back - x).norm());
        let mut mirror = x;
        mirror[2] = -x[2];
        let near_mirror = mirror + Vec6::new(1e-4, -2e-4, 3e-4, 0.0, 0.0, 0.0);
        let back = settle(&sc, &z, &near_mirror, lf).expect("near the mirror");
        assert!(
            (back - mirror).norm() < 1e-9,
            "{:e}",
            (back - mirror).norm()
        );
    }

    /// The noise of the per-sample fit measures the noise (N ≥ 10) within the scatter of a
    /// median of 200 draws (about 10 % of the variance), and the floor holds it on exact data.
    #[test]
    fn the_fit_noise_is_the_noise() {
        let sigma: f64 = 0.01;
        let (sc0, _, _) = sample(12, 7, &motion(Vec3::zeros()), 0.0);
        let draws: Vec<(Vec<f64>, Vec6)> = (0..200u64)
            .map(|k| {
                let w = Vec3::new(3.0 * (k as f64).sin(), 2.0, -1.0 + 0.01 * k as f64);
                let (_, z, x) = sample_drawn(12, 7, 1000 + k, &motion(w), sigma);
                (z, x)
            })
            .collect();
        let m = draws[0].0.len();
        let lf = fit_lambda(&sc0, m, 1.0, draws.iter().map(|(z, x)| (z.as_slice(), *x))).unwrap();
        let ratio = lf / (sigma * sigma);
        assert!((0.75..1.33).contains(&ratio), "λ_fit / σ² = {ratio}");
        let exact: Vec<(Vec<f64>, Vec6)> = (0..50u64)
            .map(|k| {
                let (_, z, x) = sample(12, 7, &motion(Vec3::new(1.0, 0.1 * k as f64, 2.0)), 0.0);
                (z, x)
            })
            .collect();
        let lf = fit_lambda(&sc0, m, 1.0, exact.iter().map(|(z, x)| (z.as_slice(), *x))).unwrap();
        let zz: f64 = exact
            .iter()
            .flat_map(|(z, _)| z)
            .map(|v| v * v)
            .sum::<f64>();
        assert!(lf < 1e-20 * zz / (50 * m) as f64 && lf > 0.0, "{lf:e}");
        // Six equations: only when the states fit far better than the filter's noise.
        let (sc9, z9, x9) = sample(9, 8, &motion(Vec3::new(1.0, 2.0, 3.0)), 0.0);
        let nine = vec![(z9.clone(), x9); 30];
        let it = || nine.iter().map(|(z, x)| (z.as_slice(), *x));
        assert!(fit_lambda(&sc9, 6, 1e-10, it()).is_some());
        assert!(fit_lambda(&sc9, 6, 1e-30, it()).is_none());
    }

    /// A sample's `λ_fit`: in proportion to its size below the median, never above `λ_fit`,
    /// never below the rounding floor of its own outputs; unscaled without a median size.
    #[test]
    fn the_fit_noise_of_a_sample_scales_with_its_size() {
        let (lf, med, m) = (1e-27, 4.0, 9);
        assert_eq!(sample_lambda(lf, med, 4.0, m), lf);
        assert_eq!(sample_lambda(lf, med, 400.0, m), lf);
        let small = sample_lambda(lf, med, 4e-3, m);
        assert!((small / (lf * 1e-3) - 1.0).abs() < 1e-12, "{small:e}");
        // The floor: 1e-30 of the sample's own mean squared output (binding where `λ_fit` is
        // near the median's floor itself).
        let tiny = sample_lambda(1e-33, med, 9e-6, m);
        assert!(
            (tiny / (ROUNDING_FLOOR * 1e-6) - 1.0).abs() < 1e-12,
            "{tiny:e}"
        );
        assert_eq!(sample_lambda(lf, 0.0, 4e-3, m), lf);
        // Vanishing outputs: at most 20 orders of magnitude below `λ_fit`.
        assert_eq!(sample_lambda(lf, med, 0.0, m), lf * SMALLEST_RATIO);
    }

    /// The limit score against a dense evaluation of its definition: nalgebra's 6×6 inverse and
    /// determinant of `qQ` and of `λ₀ I + J(qQ)Jᵀ` (the Jacobian itself from central
    /// differences of the model's residual, not `JᵀJ`) at the closed-form `q̂`, which must
    /// also be the minimum over `q` at `λ₀ = 0` (the score is higher at `q̂·(1 ± 0.2)`). Uneven steps, a
    /// random N = 9 layout and states along a random walk. It fails when a block of `Q⁻¹`, the
    /// determinant of `Q`, the factor `u = dt/τ` or `q̂`'s count is wrong.
    #[test]
    fn the_vanishing_noise_score_is_its_definition() {
        let tau = 0.01;
        let layout = simgen::random_layout(9, 0.3, 17);
        let model = Model::new(&layout, None).unwrap();
        let sc = Scaled::new(&model, tau);
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mut t = 0.0;
        let mut x = Vec6::new(1.0, -0.5, 2.0, 0.02, 0.01, -0.03);
        let mut fits = Vec::new();
        let mut zs = Vec::new();
        for _ in 0..30 {
            let z: Vec<f64> = {
                let w = Vec3::new(x[0], x[1], x[2]);
                let b = Vec3::new(x[3], x[4], x[5]) / tau;
                let m = Motion::new(Vec3::new(0.3, -1.0, 9.8), b, w);
                model.reduce(&layout.outputs(&m)).z
            };
            let (mut jtj, mut jtr) = (Mat6::zeros(), Vec6::zeros());
            sc.linearise(&z, &x, &mut jtj, &mut jtr);
            fits.push((t, x, jtj));
            zs.push(z);
            let dt = 0.01 * (1.0 + rng.random::<f64>());
            t += dt;
            let step = Vec6::from_fn(|_, _| 0.05 * (rng.random::<f64>() - 0.5));
            x = Vec6::new(
                x[0] + dt / tau * x[3],
                x[1] + dt / tau * x[4],
                x[2] + dt / tau * x[5],
                x[3],
                x[4],
                x[5],
            ) + step;
        }
        let lambda0 = 1e-6;
        let got = vanishing_noise_score(tau, lambda0, &fits).unwrap();
        // The Jacobian `∂(z − r)/∂x = −∂r/∂x` by central differences of the signed residual.
        let jac = |k: usize| {
            let z = &zs[k];
            let x = fits[k].1;
            let r = |x: &Vec6| -> Vec<f64> {
                let w = Vec3::new(x[0], x[1], x[2]);
                let b = Vec3::new(x[3], x[4], x[5]);
                sc.a.iter()
                    .zip(&sc.g)
                    .zip(z)
                    .map(|((a, g), z)| z - g.dot(&b) - w.dot(&(a * w)))
                    .collect()
            };
            nalgebra::DMatrix::from_fn(6, 6, |i, j| {
                let h = 1e-6;
                let mut xp = x;
                let mut xm = x;
                xp[j] += h;
                xm[j] -= h;
                -(r(&xp)[i] - r(&xm)[i]) / (2.0 * h)
            })
        };
        // Transition `k`: `d = x*_k − F x*_{k−1}` and `qQ`, dense.
        let transition = |k: usize, q: f64| {
            let dt = fits[k].0 - fits[k - 1].0;
            let mut f = nalgebra::DMatrix::<f64>::identity(6, 6);
            let mut qm = nalgebra::DMatrix::<f64>::zeros(6, 6);
            for i in 0..3 {
                f[(i, i + 3)] = dt / tau;
                qm[(i, i)] = q * dt.powi(3) / 3.0;
                qm[(i, i + 3)] = q * tau * dt * dt / 2.0;
                qm[(i + 3, i)] = q * tau * dt * dt / 2.0;
                qm[(i + 3, i + 3)] = q * tau * tau * dt;
            }
            let x0 = nalgebra::DVector::from_column_slice(fits[k - 1].1.as_slice());
            let x1 = nalgebra::DVector::from_column_slice(fits[k].1.as_slice());
            (x1 - &f * x0, qm)
        };
        let dense = |q: f64, lambda0: f64| -> f64 {
            let mut total = 0.0;
            for k in 1..fits.len() {
                let (d, qm) = transition(k, q);
                let qi = qm.clone().try_inverse().unwrap();
                let j = jac(k);
                let s =
                    nalgebra::DMatrix::<f64>::identity(6, 6) * lambda0 + &j * &qm * j.transpose();
                total += (d.transpose() * qi * &d)[(0, 0)] + s.determinant().ln();
            }
            total
        };
        // `q̂` from the definition: the mean of `dᵀQ⁻¹d` over the 6(K − 1) components.
        let quad: f64 = (1..fits.len())
            .map(|k| {
                let (d, qm) = transition(k, 1.0);
                (d.transpose() * qm.try_inverse().unwrap() * &d)[(0, 0)]
            })
            .sum();
        let q_hat = quad / (6 * (fits.len() - 1)) as f64;
        let want = dense(q_hat, lambda0);
        // The scores are sums of 29 terms of size ~10² each (log-determinants of matrices with
        // entries of 10⁻⁸ … 10²): 1e-6 of their magnitude covers the central differences'
        // error (h = 1e-6 on states of size 1: ~1e-10 relative in J, 1e-9 in its log-det).
        let scale = fits.len() as f64 * 100.0;
        assert!((got - want).abs() <= 1e-6 * scale, "{got} against {want}");
        // The minimum over `q` in the limit itself (`λ₀ = 0`, where the determinant is
        // `q⁶ det(JQJᵀ)`; with `λ₀ > 0` the minimum moves by the regularisation).
        let at = dense(q_hat, 0.0);
        assert!(dense(0.8 * q_hat, 0.0) > at && dense(1.2 * q_hat, 0.0) > at);
        let got0 = vanishing_noise_score(tau, 0.0, &fits).unwrap();
        assert!((got0 - at).abs() <= 1e-6 * scale, "{got0} against {at}");
    }

    /// An exact fit is found from a state near it, and none for outputs that no state fits:
    /// on N = 9 the sample's mirror-free fit, on N = 10 (seven equations) outputs with noise
    /// leave a residual.
    #[test]
    fn an_exact_fit_is_only_an_exact_fit() {
        let truth = motion(Vec3::new(1.0, 2.0, -0.5));
        let (sc, z, x) = sample(9, 3, &truth, 0.0);
        let lambda0 = ROUNDING_FLOOR * z.iter().map(|v| v * v).sum::<f64>() / 6.0;
        let near = x + Vec6::new(0.01, -0.02, 0.005, 0.001, 0.0, -0.002);
        let (xs, _) = exact_fit(&sc, &z, &near, lambda0).unwrap();
        assert!((xs - x).norm() <= 1e-9 * x.norm(), "{xs} against {x}");
        let (sc10, z10, x10) = sample(10, 3, &truth, 0.01);
        assert!(exact_fit(&sc10, &z10, &x10, lambda0).is_none());
    }

    /// The 3-2-2-2 arrangement (the preset's geometry, L = 0.1 m) has a rate line along an
    /// axis, and rates along it give the outputs of rest to rounding at any magnitude; random
    /// nine-sensor layouts have none.
    #[test]
    fn the_three_two_arrangement_has_a_rate_line() {
        use kinematics::{Layout, Sensor};
        let l = 0.1;
        let ex = Vec3::x();
        let ey = Vec3::y();
        let ez = Vec3::z();
        let spec = || -> Layout {
            let s = [
                (Vec3::zeros(), ex),
                (Vec3::zeros(), ey),
                (Vec3::zeros(), ez),
                (ex * l, ey),
                (ex * l, ez),
                (ey * l, ex),
                (ey * l, ez),
                (ez * l, ex),
                (ez * l, ey),
            ];
            Layout::new(
                s.iter()
                    .enumerate()
                    .map(|(i, (r, d))| Sensor::new(format!("s{i}"), *r, *d).unwrap())
                    .collect(),
            )
            .unwrap()
        };
        let sc = Scaled::new(&Model::new(&spec(), None).unwrap(), 0.01);
        let v = rate_line(&sc).expect("a rate line");
        assert!(
            [ex, ey, ez].iter().any(|a| a.dot(&v).abs() > 1.0 - 1e-12),
            "{v}"
        );
        let zero = vec![0.0; 6];
        for c in [0.1, 10.0] {
            let w = v * c;
            let b = sc.best_rate_change(&zero, &w).unwrap();
            let r = sc.residual(&zero, &Vec6::new(w.x, w.y, w.z, b.x, b.y, b.z));
            assert!(r <= 1e-28 * c.powi(4), "c {c}: {r:e}");
        }
        for seed in 0..20 {
            let layout = simgen::random_layout(9, 0.3, seed);
            let sc = Scaled::new(&Model::new(&layout, None).unwrap(), 0.01);
            assert!(rate_line(&sc).is_none(), "seed {seed}");
        }
    }

    /// Two exact fits of one N = 9 sample: from the wrong one, a neighbour on the motion's
    /// track (the trapezoid from the true state, one time unit away, either side) leads to the
    /// true fit; a neighbour on the wrong fit's own track keeps it; a neighbour beyond
    /// [`NEIGHBOUR_STEPS`] is not looked at. It fails when the trapezoid's sign of `u` or its
    /// half is wrong.
    #[test]
    fn the_fit_nearer_the_neighbour_s_track_is_taken() {
        // A time unit of 1 s: the scaled `Ω̇` terms are of the size of the rates, so the
        // trapezoid's form matters.
        let tau = 1.0;
        let truth = motion(Vec3::new(0.8, -1.5, 2.0));
        let mut found = None;
        for seed in 0..50 {
            let layout = simgen::random_layout(9, 0.3, seed);
            let model = Model::new(&layout, None).unwrap();
            let sc = Scaled::new(&model, tau);
            let y = layout.outputs(&truth);
            let z = model.reduce(&y).z;
            let w = truth.ang_rate;
            let mut br = crate::kalman::acquire::Branches::new(&layout, None).unwrap();
            let other = br
                .all(&y, &[w, -w], 0.0, false)
                .into_iter()
                .map(|(wb, bb, _)| Vec6::new(wb.x, wb.y, wb.z, bb.x * tau, bb.y * tau, bb.z * tau))
                .find(|x| {
                    let wb = Vec3::new(x[0], x[1], x[2]);
                    (wb - w).norm().min((wb + w).norm()) > 0.05
                });
            if let Some(x) = other {
                found = Some((sc, z, x));
                break;
            }
        }
        let (sc, z, wrong) = found.expect("a layout whose sample has a second fit");
        let lf = ROUNDING_FLOOR * z.iter().map(|v| v * v).sum::<f64>() / 6.0;
        let (wrong, rw) = nearest_fit(&sc, &z, &wrong);
        assert!(rw <= gate(6) * lf, "{rw:e}");
        let w = truth.ang_rate;
        let b = truth.ang_accel * tau;
        let x = Vec6::new(w.x, w.y, w.z, b.x, b.y, b.z);
        for u in [1.0, -1.0] {
            // The neighbour's state: Ω̇ moved by (0.3, 0.2, −0.1) rad/s² and the rate the
            // trapezoid gives.
            let on_track = |x: &Vec6| {
                let mut nb = *x;
                for (i, d) in [0.3, 0.2, -0.1].into_iter().enumerate() {
                    nb[i + 3] = x[i + 3] + d;
                    nb[i] = x[i] + u * 0.5 * (x[i + 3] + nb[i + 3]);
                }
                nb
            };
            let got = nearer_the_neighbour(&sc, &z, &wrong, lf, u, &on_track(&x));
            assert!(
                (got - x).norm() <= 1e-9 * x.norm(),
                "u {u}: {got} against {x}"
            );
            let kept = nearer_the_neighbour(&sc, &z, &wrong, lf, u, &on_track(&wrong));
            assert_eq!(kept, wrong);
        }
        let far = nearer_the_neighbour(&sc, &z, &wrong, lf, 5.0, &x);
        assert_eq!(far, wrong);
    }
}
