//! Where the filter starts and re-starts: every per-sample branch of one sample (N ≥ 9, from
//! the pencil of [`crate::Pencil`] polished by the weighted [`crate::ml`] refinement), and for
//! N = 7, 8, where one sample does not determine `Ω`, a short batch Gauss–Newton over the first
//! samples from many starts.

use kinematics::{Layout, Vec3};

use super::model::{Mat6, Model, Vec6};
use crate::ml::{Projection, Reduced as MlReduced, RefineOptions, refine_reduced};
use crate::pencil::{Branch, Pencil};
use crate::{Elimination, ReconError};

/// Start directions of the multistart searches (one of each ± pair).
const DIRS: [[f64; 3]; 13] = [
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, 1.0, -1.0],
    [1.0, 1.0, 1.0],
    [1.0, 1.0, -1.0],
    [1.0, -1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

/// Per-sample branches of a layout with N ≥ 9.
#[derive(Clone, Debug)]
pub(crate) struct Branches {
    elim: Elimination,
    pencil: Pencil,
    proj: Projection,
    p: Vec<f64>,
    big_p: Vec<f64>,
    reduced: MlReduced,
    found: Vec<Branch>,
}

impl Branches {
    pub(crate) fn new(layout: &Layout, noise: Option<&[f64]>) -> Result<Self, ReconError> {
        let elim = Elimination::new(layout)?;
        let pencil = Pencil::new(&elim)?;
        let proj = Projection::new(layout, noise)?;
        let reduced = proj.reduce(&vec![0.0; layout.len()])?;
        Ok(Self {
            p: vec![0.0; elim.sensors()],
            big_p: vec![0.0; elim.equations()],
            elim,
            pencil,
            proj,
            reduced,
            found: Vec::new(),
        })
    }

    /// Every branch `(Ω, Ω̇, cost)` of the raw sample `y`, polished by weighted least squares
    /// (`cost`: the sample's projected cost at the branch, χ² when the noise is given), with
    /// `seeds` (e.g. a prediction) among the starts; `noise_tol` is an absolute residual of the
    /// projected equations allowed by noise.
    ///
    /// With `multistart`, the weighted refinement also starts from 13 directions × 4
    /// magnitudes, so a sample on which the pencil misses a branch under noise still yields it;
    /// minima whose cost exceeds 4× the best (plus rounding) are dropped.
    pub(crate) fn all(
        &mut self,
        y: &[f64],
        seeds: &[Vec3],
        noise_tol: f64,
        multistart: bool,
    ) -> Vec<(Vec3, Vec3, f64)> {
        if self.elim.ideal_outputs(y, &mut self.p).is_err() {
            return Vec::new();
        }
        self.elim.project(&self.p, &mut self.big_p);
        let scale = self.p.iter().map(|v| v * v).sum::<f64>().sqrt();
        // Without a noise level, allow residuals up to 1e-3 of the data (σ ≲ 1e-3 |p|/√m).
        let noise_tol = if noise_tol > 0.0 {
            noise_tol
        } else {
            1e-3 * scale
        };
        self.pencil.branches(
            self.elim.a(),
            &self.big_p,
            seeds,
            scale,
            noise_tol,
            &mut self.found,
        );
        if self.proj.reduce_into(y, &mut self.reduced).is_err() {
            return Vec::new();
        }
        let opts = RefineOptions::default();
        let mut starts: Vec<Vec3> = self.found.iter().map(|b| b.omega).collect();
        if multistart {
            for d in DIRS {
                let u = Vec3::from(d).normalize();
                for mag in [0.3, 1.0, 3.0, 10.0] {
                    starts.push(u * mag);
                }
            }
        }
        let mut out = self.refined(&starts, &opts);
        let best = out.iter().map(|o| o.2).fold(f64::INFINITY, f64::min);
        let zz: f64 = self.reduced.rhs.iter().map(|v| v * v).sum();
        out.retain(|o| o.2 <= 4.0 * best + 1e-20 * zz);
        out.sort_by(|a, b| a.2.total_cmp(&b.2));
        out.truncate(8);
        out
    }

    /// The weighted least-squares minima `(Ω, Ω̇, cost)` of the raw sample `y` reached from
    /// `seeds` alone (no pencil: a few refinements, a fraction of [`Branches::all`]'s cost),
    /// duplicates merged.
    pub(crate) fn seeded(&mut self, y: &[f64], seeds: &[Vec3]) -> Vec<(Vec3, Vec3, f64)> {
        if self.proj.reduce_into(y, &mut self.reduced).is_err() {
            return Vec::new();
        }
        self.refined(seeds, &RefineOptions::default())
    }

    /// The minima `(Ω, Ω̇, cost)` of the reduced sample refined from each of `starts`, in
    /// their order; a refinement that crossed to the other sign is kept as found, duplicates
    /// merged.
    fn refined(&self, starts: &[Vec3], opts: &RefineOptions) -> Vec<(Vec3, Vec3, f64)> {
        let mut out: Vec<(Vec3, Vec3, f64)> = Vec::new();
        for start in starts {
            let Ok(r) = refine_reduced(&self.proj, &self.reduced, *start, opts) else {
                continue;
            };
            let w = r.motion.ang_rate;
            if r.motion.is_finite()
                && !out
                    .iter()
                    .any(|(o, _, _)| (o - w).norm() <= 1e-6 * (1.0 + w.norm()))
            {
                out.push((w, r.motion.ang_accel, r.cost));
            }
        }
        out
    }
}

/// Samples of the constant-jerk batch fit at the head of the start window.
pub(crate) const JERK_SAMPLES: usize = 24;
/// Constant-jerk minima (best first, each with its mirror) smoothed over the whole start
/// window at least ...
const SMOOTHED_MINIMA: usize = 4;
/// ... and at most, until one of them fits consistently.
const MAX_SMOOTHED: usize = 12;
/// Largest mean normalised innovation squared per equation of a fit taken as consistent (1
/// expected; the noise level comes from 24 samples and the ratio is fixed, so a good fit may
/// sit a few times above; a wrong basin measured 30 or more, and at 2 or 5 two and one of the
/// 200 N = 7 sign starts of the report lost the true basin by stopping too early).
const CONSISTENT_NIS: f64 = 10.0;
/// The jerk-to-noise ratio `ρ = q τ tr(GᵀG)/(3λ)` of the start smoothing (the smooth records
/// of docs/filtering.md tune to `ρ ≈ 3–15`; the result is insensitive over `10^{−1}…10^4`).
const START_RATIO: f64 = 10.0;
/// Most forward–backward passes of the start smoothing.
const START_PASSES: usize = 6;

/// The batch start for N = 7, 8 from `samples` (time, projected outputs; the first of them
/// is the start).
///
/// 1. `(Ω₀, Ω̇₀)` minimising `Σ_k ‖z_k − GΩ̇(t_k) − h(Ω(t_k))‖²` over the first
///    [`JERK_SAMPLES`] under a constant jerk (a third unknown), by Levenberg–Marquardt from 13
///    directions × 6 magnitudes: the distinct local minima.
/// 2. When there are more samples: the minima, best first, and the mirror `−Ω₀` of each
///    refined by [`smooth_start`] over all of them (noise variance from the best constant-jerk
///    fit, `ρ =` [`START_RATIO`]): at least [`SMOOTHED_MINIMA`], at most [`MAX_SMOOTHED`],
///    until one fits consistently ([`CONSISTENT_NIS`]); when none does, the constant-jerk
///    minima as they are. **Why**: at N = 7 the 4 equations per sample
///    leave the constant-jerk cost nearly flat over tenths of a rad/s (measured: the minimum
///    reached from the true start 0.8 rad/s from it, wrong-basin minima within 3 % of its
///    cost), and a filter started there converges slowly or to a wrong basin; the smoothing
///    over 1 s of data reaches the true start to 0.003 rad/s from the same minima, with a
///    likelihood that separates the basins by thousands.
///
/// Returns the distinct results best first (by cost in 1, by `−2 log L` in 2), each with its
/// information matrix (physical units, unit noise).
pub(crate) fn batch_start(model: &Model, samples: &[(f64, &[f64])]) -> Vec<(Vec6, f64, Mat6)> {
    let short = &samples[..samples.len().min(JERK_SAMPLES)];
    let minima = jerk_minima(model, short);
    if samples.len() <= short.len() || minima.is_empty() {
        return minima;
    }
    let (lambda, q) = start_noise(model, short, minima[0].1);
    let mut out: Vec<(Vec6, f64, Mat6)> = Vec::new();
    let mut consistent = false;
    for (k, (x, _, info)) in minima.iter().enumerate().take(MAX_SMOOTHED) {
        if k >= SMOOTHED_MINIMA && consistent {
            break;
        }
        let mirror = Vec6::new(-x[0], -x[1], -x[2], x[3], x[4], x[5]);
        for st in [*x, mirror] {
            let (xs, ll, is, nis) = smooth_start(model, samples, st, info, lambda, q, START_PASSES);
            if !ll.is_finite() {
                continue;
            }
            consistent |= nis <= CONSISTENT_NIS;
            let w = Vec3::new(xs[0], xs[1], xs[2]);
            match out.iter().position(|(o, _, _)| {
                (Vec3::new(o[0], o[1], o[2]) - w).norm() < 1e-4 * (1.0 + w.norm())
            }) {
                Some(j) if ll < out[j].1 => out[j] = (xs, ll, is),
                Some(_) => {}
                None => out.push((xs, ll, is)),
            }
        }
    }
    if !consistent {
        // Nothing the smoothing explained: the constant-jerk minima as they are.
        return minima;
    }
    out.sort_by(|a, b| a.1.total_cmp(&b.1));
    out
}

/// The noise variance and jerk density of the start smoothing: `λ` = 1 for known noise, else
/// the best constant-jerk fit's cost over its degrees of freedom (floored at 10⁻²⁰ of the mean
/// square datum, for exact data); `q = START_RATIO · 3λ/(τ tr(GᵀG))`.
fn start_noise(model: &Model, short: &[(f64, &[f64])], cost: f64) -> (f64, f64) {
    let m = model.equations();
    let lambda = if model.known_noise() {
        1.0
    } else {
        let zz: f64 = short
            .iter()
            .flat_map(|(_, z)| z.iter())
            .map(|v| v * v)
            .sum();
        let n = (short.len() * m) as f64;
        (cost / (n - 9.0).max(1.0)).max(1e-20 * zz / n.max(1.0))
    };
    let tau = if short.len() > 1 {
        short[1].0 - short[0].0
    } else {
        1e-3
    };
    let s_a = model.g().iter().map(|g| g.norm_squared()).sum::<f64>() / 3.0;
    (lambda, START_RATIO * lambda / (tau * s_a))
}

/// The distinct local minima of the constant-jerk batch fit over `samples`, best first.
fn jerk_minima(model: &Model, samples: &[(f64, &[f64])]) -> Vec<(Vec6, f64, Mat6)> {
    const MAGNITUDES: [f64; 6] = [0.05, 0.3, 1.0, 3.0, 10.0, 30.0];
    let mut minima: Vec<(Vec6, f64, Mat6)> = Vec::new();
    for d in DIRS {
        let u = Vec3::from(d).normalize();
        for mag in MAGNITUDES {
            let w0 = u * mag;
            let b0 = omega_dot_given(model, samples, &w0);
            let start = Vec6::new(w0.x, w0.y, w0.z, b0.x, b0.y, b0.z);
            let (x, cost, info) = batch_lm(model, samples, start);
            if !cost.is_finite() {
                continue;
            }
            let w = Vec3::new(x[0], x[1], x[2]);
            if let Some(k) = minima.iter().position(|(o, _, _)| {
                (Vec3::new(o[0], o[1], o[2]) - w).norm() < 1e-4 * (1.0 + w.norm())
            }) {
                if cost < minima[k].1 {
                    minima[k] = (x, cost, info);
                }
            } else {
                minima.push((x, cost, info));
            }
        }
    }
    minima.sort_by(|a, b| a.1.total_cmp(&b.1));
    minima
}

/// The batch result nearest `start`, as [`batch_start`] for one start: `(x, cost,
/// information)`.
pub(crate) fn polish(model: &Model, samples: &[(f64, &[f64])], start: Vec6) -> (Vec6, f64, Mat6) {
    let short = &samples[..samples.len().min(JERK_SAMPLES)];
    let (x, cost, info) = batch_lm(model, short, start);
    if samples.len() <= short.len() || !cost.is_finite() {
        return (x, cost, info);
    }
    let (lambda, q) = start_noise(model, short, cost);
    let (xs, ll, is, _) = smooth_start(model, samples, x, &info, lambda, q, START_PASSES);
    if ll.is_finite() {
        (xs, ll, is)
    } else {
        (x, cost, info)
    }
}

/// Least-squares `Ω̇` over the window for a fixed `Ω` (ignoring `Ω̇`'s effect on `Ω`).
fn omega_dot_given(model: &Model, samples: &[(f64, &[f64])], w: &Vec3) -> Vec3 {
    let mut n = kinematics::Mat3::zeros();
    let mut r = Vec3::zeros();
    for (_, z) in samples {
        for ((a, g), z) in model.forms().iter().zip(model.g()).zip(z.iter()) {
            n += g * g.transpose();
            r += g * (z - w.dot(&(a * w)));
        }
    }
    n.try_inverse().map_or(Vec3::zeros(), |ni| ni * r)
}

type Vec9 = nalgebra::SVector<f64, 9>;
type Mat9 = nalgebra::SMatrix<f64, 9, 9>;

/// Residual cost and normal equations of the batch problem at `x = (Ω₀, Ω̇₀, Ω̈)` under a
/// constant jerk over the window: `Ω̇ = Ω̇₀ + s Ω̈`, `Ω = Ω₀ + s Ω̇₀ + s²/2 Ω̈`, `s = t − t₀`.
fn batch_normal(model: &Model, samples: &[(f64, &[f64])], x: &Vec9) -> (f64, Mat9, Vec9) {
    let t0 = samples[0].0;
    let w0 = Vec3::new(x[0], x[1], x[2]);
    let b0 = Vec3::new(x[3], x[4], x[5]);
    let j = Vec3::new(x[6], x[7], x[8]);
    let mut cost = 0.0;
    let mut jtj = Mat9::zeros();
    let mut jtr = Vec9::zeros();
    for (t, z) in samples {
        let s = t - t0;
        let w = w0 + b0 * s + j * (0.5 * s * s);
        let b = b0 + j * s;
        for ((a, g), z) in model.forms().iter().zip(model.g()).zip(z.iter()) {
            let aw = a * w * 2.0;
            let r = z - g.dot(&b) - 0.5 * w.dot(&aw);
            let jb = g + aw * s;
            let jj = g * s + aw * (0.5 * s * s);
            let row =
                Vec9::from_column_slice(&[aw.x, aw.y, aw.z, jb.x, jb.y, jb.z, jj.x, jj.y, jj.z]);
            cost += r * r;
            jtj += row * row.transpose();
            jtr += row * r;
        }
    }
    (cost, jtj, jtr)
}

/// Levenberg–Marquardt on the batch problem from `start = (Ω₀, Ω̇₀)` (jerk 0); returns
/// `(Ω₀, Ω̇₀)`, the cost and the marginal information of `(Ω₀, Ω̇₀)`.
fn batch_lm(model: &Model, samples: &[(f64, &[f64])], start: Vec6) -> (Vec6, f64, Mat6) {
    let mut x = Vec9::zeros();
    x.fixed_rows_mut::<6>(0).copy_from(&start);
    let (mut cost, mut jtj, mut jtr) = batch_normal(model, samples, &x);
    let mut mu = 1e-3;
    for _ in 0..100 {
        let d = jtj.diagonal();
        let dmax = d.max();
        if !(dmax > 0.0 && dmax.is_finite()) {
            break;
        }
        let damp = Mat9::from_diagonal(&d.map(|v| v.max(1e-12 * dmax))) * mu;
        let Some(c) = (jtj + damp).cholesky() else {
            mu *= 10.0;
            continue;
        };
        let step = c.solve(&jtr);
        let xn = x + step;
        let (cn, jn, rn) = batch_normal(model, samples, &xn);
        if cn < cost {
            let rel = (cost - cn) / cost.max(f64::MIN_POSITIVE);
            x = xn;
            cost = cn;
            jtj = jn;
            jtr = rn;
            mu = (mu * 0.2).max(1e-12);
            if rel < 1e-14 {
                break;
            }
        } else {
            mu *= 10.0;
            if mu > 1e10 {
                break;
            }
        }
    }
    // Marginal information of the first six: the inverse of their covariance block.
    let tr = jtj.trace().max(f64::MIN_POSITIVE);
    let info = (jtj + Mat9::identity() * (1e-12 * tr))
        .cholesky()
        .map(|c| c.inverse().fixed_view::<6, 6>(0, 0).into_owned())
        .and_then(|cov| cov.cholesky().map(|c| c.inverse()))
        .unwrap_or_else(|| jtj.fixed_view::<6, 6>(0, 0).into_owned());
    (x.fixed_rows::<6>(0).into_owned(), cost, info)
}

/// Refines a start by iterated smoothing of the window under the process model.
///
/// From `start = (Ω₀, Ω̇₀)` with information `info` (physical units, unit noise, e.g. of the
/// batch fit), up to `passes` times: an iterated EKF forward over `samples` (the filter's
/// process model with jerk density `q`, noise variance `lambda` on every projected equation),
/// the Rauch–Tung–Striebel pass back, and the smoothed state at the first sample as the next
/// pass's start under the same prior covariance, so that each pass linearises along a better
/// trajectory (an approximate Gauss–Newton on the whole window); it stops early when the
/// start moves by less than a tenth of its smoothed 1-σ. The window grows by doubling from
/// twice [`JERK_SAMPLES`], each stage started from the last. Returns the smoothed `(Ω₀, Ω̇₀)`,
/// `−2 log L` of the last forward pass (its innovations), the smoothed information at the
/// first sample (physical units, unit noise) and the mean normalised innovation squared per
/// equation (≈ 1 for a consistent fit). A failed factorisation or a non-finite value returns
/// the start unchanged with an infinite cost.
pub(crate) fn smooth_start(
    model: &Model,
    samples: &[(f64, &[f64])],
    start: Vec6,
    info: &Mat6,
    lambda: f64,
    q: f64,
    passes: usize,
) -> (Vec6, f64, Mat6, f64) {
    // Over a window doubling from the constant-jerk fit's, each stage started from the last:
    // a start far from the true trajectory is pulled in by the samples it fits before it is
    // linearised along the whole window (growing fourfold at a time lost the true basin from
    // a start 0.24 rad/s from it).
    let mut len = (2 * JERK_SAMPLES).min(samples.len());
    let mut x = start;
    let mut i = *info;
    let mut last: Option<(Vec6, f64, Mat6, f64)> = None;
    loop {
        let r = smooth_pass(model, &samples[..len], x, &i, lambda, q, passes);
        if !(r.1.is_finite() && r.3 <= CONSISTENT_NIS) {
            // The process model at this ratio does not explain the longer window (a pulse it
            // cannot follow, or a wrong basin): the longest window it explained, if any.
            return last.unwrap_or(r);
        }
        if len == samples.len() {
            return r;
        }
        x = r.0;
        i = r.2;
        last = Some(r);
        len = (2 * len).min(samples.len());
    }
}

fn smooth_pass(
    model: &Model,
    samples: &[(f64, &[f64])],
    start: Vec6,
    info: &Mat6,
    lambda: f64,
    q: f64,
    passes: usize,
) -> (Vec6, f64, Mat6, f64) {
    let fail = (start, f64::INFINITY, *info, f64::INFINITY);
    if samples.is_empty() || !(lambda > 0.0 && lambda.is_finite() && q > 0.0 && q.is_finite()) {
        return fail;
    }
    // The prior of the first sample: the start's information inflated a hundredfold, the rate
    // within 3 max(|Ω₀|, 1 rad/s), as the filter's own start.
    let w0 = Vec3::new(start[0], start[1], start[2]);
    let bound = 3.0 * w0.norm().max(1.0);
    let mut prior = info / (100.0 * lambda);
    for i in 0..3 {
        prior[(i, i)] += 1.0 / (bound * bound);
    }
    let tr = prior.trace().max(f64::MIN_POSITIVE);
    let Some(p0) = (prior + Mat6::identity() * (1e-12 * tr))
        .cholesky()
        .map(|c| c.inverse())
    else {
        return fail;
    };
    let k = samples.len();
    let mut fwd: Vec<(Vec6, Mat6, Vec6, Mat6)> = Vec::with_capacity(k);
    let mut x0 = start;
    let mut out = fail;
    for _ in 0..passes.max(1) {
        fwd.clear();
        let mut ll = 0.0;
        let mut nis = 0.0;
        let (mut x, mut p) = (x0, p0);
        for (i, (t, z)) in samples.iter().enumerate() {
            let (xb, pb) = if i == 0 {
                (x, p)
            } else {
                let f = transition(t - samples[i - 1].0);
                (
                    f * x,
                    f * p * f.transpose() + noise(t - samples[i - 1].0, q),
                )
            };
            let Some((xu, pu, c, e)) = iterated_update(model, z, &xb, &pb, lambda) else {
                return fail;
            };
            ll += c;
            nis += e;
            fwd.push((xb, pb, xu, pu));
            x = xu;
            p = pu;
        }
        // Rauch–Tung–Striebel back to the first sample.
        let (mut xs, mut ps) = (x, p);
        for i in (0..k - 1).rev() {
            let (_, _, xf, pf) = fwd[i];
            let (xb1, pb1, _, _) = fwd[i + 1];
            let f = transition(samples[i + 1].0 - samples[i].0);
            let Some(c) = pb1.cholesky() else {
                return fail;
            };
            // C = P_f Fᵀ P̄⁻¹: P̄ Cᵀ = F P_f.
            let gain = c.solve(&(f * pf)).transpose();
            xs = xf + gain * (xs - xb1);
            ps = pf + gain * (ps - pb1) * gain.transpose();
        }
        let ps = (ps + ps.transpose()) / 2.0;
        if !(ll.is_finite() && xs.iter().chain(ps.iter()).all(|v| v.is_finite())) {
            return fail;
        }
        let tr = ps.trace().max(f64::MIN_POSITIVE);
        let info = (ps + Mat6::identity() * (1e-12 * tr))
            .cholesky()
            .map_or(*info, |c| c.inverse() * lambda);
        let moved = (0..6)
            .map(|i| ((xs[i] - x0[i]) / ps[(i, i)].sqrt().max(f64::MIN_POSITIVE)).powi(2))
            .sum::<f64>()
            .sqrt();
        out = (xs, ll, info, nis / (k * model.equations()) as f64);
        x0 = xs;
        if moved < 0.1 {
            break;
        }
    }
    out
}

/// `F = [[I, dt I], [0, I]]`.
fn transition(dt: f64) -> Mat6 {
    let mut f = Mat6::identity();
    for i in 0..3 {
        f[(i, i + 3)] = dt;
    }
    f
}

/// `Q = q [[dt³/3, dt²/2], [dt²/2, dt]] ⊗ I₃`.
fn noise(dt: f64, q: f64) -> Mat6 {
    let mut m = Mat6::zeros();
    for i in 0..3 {
        m[(i, i)] = q * dt * dt * dt / 3.0;
        m[(i, i + 3)] = q * dt * dt / 2.0;
        m[(i + 3, i)] = q * dt * dt / 2.0;
        m[(i + 3, i + 3)] = q * dt;
    }
    m
}

/// The iterated EKF update of `(x̄, P̄)` with one projected sample `z` of noise variance `λ`
/// per equation: Gauss–Newton on `‖z − h(x)‖²/λ + ‖x − x̄‖²_{P̄⁻¹}` (at most 8 iterations, to a
/// step below 10⁻⁴ of the prior 1-σ). Returns the posterior, its covariance and the sample's
/// `−2 log L` term `rᵀ S⁻¹ r + log det S` and its first part (the normalised innovation
/// squared) at the prior (`S = H P̄ Hᵀ + λI`; by the Woodbury
/// identity and the matrix determinant lemma, `rᵀS⁻¹r = (‖r‖² − (Hᵀr)ᵀ(λP̄⁻¹ + HᵀH)⁻¹Hᵀr)/λ`
/// and `det S = λ^m det(P̄⁻¹ + HᵀH/λ) det P̄`).
fn iterated_update(
    model: &Model,
    z: &[f64],
    xb: &Vec6,
    pb: &Mat6,
    lambda: f64,
) -> Option<(Vec6, Mat6, f64, f64)> {
    let cb = pb.cholesky()?;
    let pinv = cb.inverse();
    let logdet = |c: &nalgebra::Cholesky<f64, nalgebra::Const<6>>| -> f64 {
        c.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum()
    };
    let logdet_pb = logdet(&cb);
    let m = model.equations() as f64;
    let lin = |x: &Vec6| {
        let w = Vec3::new(x[0], x[1], x[2]);
        let b = Vec3::new(x[3], x[4], x[5]);
        let mut jtj = Mat6::zeros();
        let mut jtr = Vec6::zeros();
        let mut cost = 0.0;
        for ((a, g), z) in model.forms().iter().zip(model.g()).zip(z) {
            let aw = a * w;
            let r = z - g.dot(&b) - w.dot(&aw);
            let row = Vec6::new(2.0 * aw.x, 2.0 * aw.y, 2.0 * aw.z, g.x, g.y, g.z);
            jtj += row * row.transpose();
            jtr += row * r;
            cost += r * r;
        }
        (jtj / lambda, jtr / lambda, cost / lambda)
    };
    let sd = Vec6::from_fn(|i, _| pb[(i, i)].sqrt().max(f64::MIN_POSITIVE));
    let mut x = *xb;
    let mut ll = f64::NAN;
    let mut nis = f64::NAN;
    let mut post = None;
    for it in 0..8 {
        let (jtj, jtr, cost) = lin(&x);
        let c = (pinv + jtj).cholesky()?;
        if it == 0 {
            nis = cost - jtr.dot(&c.solve(&jtr));
            ll = nis + logdet(&c) + logdet_pb + m * lambda.ln();
        }
        let step = c.solve(&(jtr + pinv * (xb - x)));
        x += step;
        post = Some(c);
        if step.component_div(&sd).norm() < 1e-4 {
            break;
        }
    }
    let (jtj, _, _) = lin(&x);
    let p = match (pinv + jtj).cholesky() {
        Some(c) => c.inverse(),
        None => post?.inverse(),
    };
    Some((x, (p + p.transpose()) / 2.0, ll, nis))
}

#[cfg(test)]
mod tests {
    use super::*;
    use kinematics::Motion;
    use simgen::SensorNoise;

    /// The smooth motion of the tables (`simgen::smooth_record`).
    fn smooth(seed: u64, samples: usize) -> Vec<(f64, Motion)> {
        simgen::smooth_record(seed, samples)
    }

    /// For an N-sensor layout and the smooth motion of `seed` (σ = 0.01 m/s², nothing
    /// given), the distance from the true `Ω₀` or its mirror of the nearest of the first four
    /// results of [`batch_start`] over `samples` samples, and the same for the constant-jerk
    /// fit over the first [`JERK_SAMPLES`] alone (the start before the smoothing).
    fn start_error(n: usize, seed: u64, samples: usize) -> (f64, f64) {
        let layout = simgen::random_layout(n, 0.3, seed);
        let rec = smooth(seed, samples);
        let ms: Vec<Motion> = rec.iter().map(|r| r.1).collect();
        let ys = simgen::sensor_outputs(&layout, &ms, SensorNoise::Gaussian { sigma: 0.01 }, seed);
        let model = Model::new(&layout, None).unwrap();
        let zs: Vec<Vec<f64>> = ys.iter().map(|y| model.reduce(y).z).collect();
        let window: Vec<(f64, &[f64])> = rec
            .iter()
            .zip(&zs)
            .map(|((t, _), z)| (*t, z.as_slice()))
            .collect();
        let w0 = rec[0].1.ang_rate;
        let err = |v: &[(Vec6, f64, Mat6)]| {
            v.iter()
                .take(4)
                .map(|(x, _, _)| {
                    let w = Vec3::new(x[0], x[1], x[2]);
                    (w - w0).norm().min((w + w0).norm())
                })
                .fold(f64::INFINITY, f64::min)
        };
        (
            err(&batch_start(&model, &window)),
            err(&jerk_minima(&model, &window[..JERK_SAMPLES])),
        )
    }

    /// The start of the smoother for N = 7, 8 on 40 smooth records of the report's kind
    /// (σ = 0.01 m/s², nothing given): one of the first four batch results is within
    /// 0.05 rad/s of the true `Ω₀` or its mirror (the sign is decided later, over the
    /// tuning window). Measured: 36 of 40, and 186 of 200 on a longer run; the constant-jerk
    /// fit over the first 24 samples alone, as before: 12 of 40 (70 of 200).
    #[test]
    fn batch_start_finds_the_true_start_at_n7_8() {
        let close = (0..40u64)
            .filter(|&k| {
                let n = 7 + (k % 2) as usize;
                start_error(n, 90_000 + k, 500).0 < 0.05
            })
            .count();
        assert!(close >= 32, "{close} of 40 starts within 0.05 rad/s");
    }

    /// The N = 7 record of the report's sign table whose start was 0.8 rad/s off (the
    /// constant-jerk minimum reached even from the true start) and ended on the wrong sign:
    /// the best batch result is now the true start (measured 0.007 rad/s from it).
    #[test]
    fn batch_start_resolves_a_flat_constant_jerk_fit() {
        let (e, old) = start_error(7, 27_085, 500);
        assert!(e < 0.05, "{e}");
        assert!(old > 0.5, "the constant-jerk fit alone: {old}");
    }
}
