//! Per-unit sampling-time offsets: the first-order model, its per-sample solver, the
//! estimation of the clocks from the accelerometers alone, and the timing-aware
//! [`recon::sequence::Estimator`].
//!
//! # The per-sample model
//! With offsets `δ_u` (s) of the units at one host sample, axis `j` (unit `u(j)`) reads, to
//! first order in `δ`,
//!
//! ```text
//! p_j = s_j·σ_L + c_j·Ω̇ + ΩᵀM_jΩ + δ_u (s_j·σ̇_L + c_j·Ω̈) + δ_u·2ΩᵀM_jΩ̇,
//! ```
//!
//! `p_j = (y_j − b_j)/k_j`. `σ̇_L` and `Ω̈` are free per sample: the columns `δ_u s_jᵀ`,
//! `δ_u c_jᵀ` join `H = [s_jᵀ c_jᵀ]`, and the twelve nuisances are projected out of the
//! weighted data (`W = diag(k_j/σ_j)`) exactly like `σ_L`, `Ω̇` in `recon::ml`: the cost
//! `‖(I − Q₁Q₁ᵀ) W (p − q(Ω))‖²` (`Q₁` from the QR factor of `W H_δ`) is minimised over `Ω`
//! by Levenberg–Marquardt with the exact Jacobian `−2 (I − Q₁Q₁ᵀ) W (M_jΩ)ᵀ`. The last term,
//! second order in the motion, uses `Ω̇` of the previous iterate (moved to the data side).
//! With `δ = 0` the problem is `recon::ml`'s.
//!
//! # The clocks from the accelerometers alone ([`estimate_clocks`])
//! `δ_u(n) = mean_v a_v(n) − a_u(n)`, `a_u(n) = T·frac(φ_u + s_u n)` (module `layout`).
//! 1. `Ω` per sample without timing (the default reconstruction of module `estimator`).
//! 2. On windows of [`WINDOW`] samples, alternating least squares for the pattern `d ∝ δ`
//!    shared by the window (`Σd = 0`, `|d| = 1`; scale and sign are not observable from one
//!    window) with `σ̇_L`, `Ω̈` free per sample; the window's weight is the cost it explains.
//! 3. `(d_u − mean)²` has its fundamental at the beat: `(frac x − ½)² = 1/12 +
//!    Σ_k cos(2πkx)/(π²k²)`, so the strongest peak of the weighted periodogram of `d_u²`
//!    starts the beat `|s_u|`.
//! 4. The signed beats and the phases of all units by the direct match of the model to the
//!    patterns ([`fit_pattern_clocks`]: the weighted mean squared cosine between each pattern
//!    and the model offsets in the window's metric `G`, coordinate sweeps on grids, each grid
//!    winner then refined continuously (the match's pieces between the sawtooths' wraps
//!    located, the best piece refined by a golden section: `match_max`), from [`STARTS`]
//!    starts and one from the periodogram alone (each unit's candidate peaks and the phase of
//!    its coefficient, the units' relative signs enumerated: `signed_start`), the best kept
//!    and then moved to a higher maximum while some unit has one with the others held
//!    (`climb_alternatives`); the period `T` and the global sign together (neither is
//!    observable to first order: scaling the offsets leaves the span of the timing columns
//!    unchanged) from the model cost with the second-order term on the most excited
//!    samples, which is a convex quadratic in `±T` with the beats and phases held
//!    (`SecondOrder`): its minimiser in closed form, clamped to `[0.2, 3]·T₀` per sign.
//! 5. The phases drift: they are tracked per block of [`BLOCK`] samples by the same match
//!    ([`track_phases_fit`]; grid, then `match_max`).
//! 6. `Ω` is solved again with the offsets.
//!
//! # Stability
//! The result is a continuous function of the input wherever the maxima it picks are
//! separated: a grid's winner alone is not (a rounding-sized change of the data moves the
//! argmax to the neighbouring cell when two cells nearly tie), so every grid winner is refined
//! continuously, and both neighbours of a tie converge to the same maximum. What remains are
//! decisions between genuinely different maxima — the best of the starts, each unit's beat
//! against its runner-up, the global sign — and their margins, in standard errors of the
//! difference of the matched means (the windows, or the scoring samples, as independent
//! draws), are reported ([`ClockFit::margin`], [`Margins`]); below [`AMBIGUOUS`] the data do
//! not make the choice. The window patterns themselves come from a fixed number of
//! alternating least-squares steps on a flat per-window problem, each step two linear least
//! squares solved by Householder QR (module `lsq`): they are continuous in the data and
//! move in proportion to a change of it, amplified (the residuals are small differences of
//! large outputs): an input perturbed by 1e-12 relative moves them by 2e-10 in the median
//! window and 7e-9 in the worst. (Solved by nalgebra's SVD they jumped instead: by up to
//! 3.4e-2 whatever the perturbation's size down to 1e-16, where the iterative decomposition
//! stopped on an inaccurate factorisation; test
//! `window_patterns_move_in_proportion_to_the_perturbation`.) Fitted to convergence the
//! per-window problem runs off to patterns concentrated on one or two units (no well
//! separated minimum without a prior on the per-sample rates), so the fixed count stays.
//! Downstream, the match has small jumps (each window's term jumps where a unit's sawtooth
//! wraps): a golden section across them decided between pieces on values a rounding-sized
//! change reorders, and the clocks moved by up to 0.14 of a beat step whatever the
//! perturbation's size. The refinement (`match_max`) therefore locates the wraps and
//! searches the smooth pieces between them: the fitted clocks now move by rounding-sized
//! amounts (tests `the_refinement_moves_by_rounding_on_rounding_sized_changes` and the
//! rounding test).

use kinematics::{Mat3, Vec3};
use nalgebra::{DMatrix, DVector};

use crate::ArrayError;
use crate::layout::{ArrayLayout, ClockModel};
use crate::lsq::{LeastSquares, centred_basis};

/// Samples per window of the pattern fit.
pub const WINDOW: usize = 4;
/// Samples per block of the phase tracking.
pub const BLOCK: usize = 250;
/// Candidate peaks per unit tried by the clock search.
pub const CANDIDATES: usize = 10;
/// Samples scoring the clock search.
pub const SCORE_SAMPLES: usize = 800;

/// The calibrated array set up for per-sample solving.
#[derive(Clone, Debug)]
pub struct ArrayModel {
    /// `k_j/σ_j`.
    pub weight: Vec<f64>,
    /// Sensitive direction `s_j`.
    pub dir: Vec<Vec3>,
    /// Lever `c_j = R_j × s_j`.
    pub lever: Vec<Vec3>,
    /// `M_j`.
    pub form: Vec<Mat3>,
    /// Bias `b_j`.
    pub bias: Vec<f64>,
    /// Scale `k_j`.
    pub scale: Vec<f64>,
    /// Unit index of each sensor.
    pub unit: Vec<usize>,
    /// Number of units.
    pub units: usize,
}

impl ArrayModel {
    /// Sets up `a` with optional per-sensor noise (default: the layout's, else 1).
    pub fn new(a: &ArrayLayout, noise: Option<&[f64]>) -> Result<Self, ArrayError> {
        let n = a.layout.len();
        if n < 9 {
            return Err(ArrayError::Degenerate(format!(
                "{n} sensors: at least 9 are needed to resolve Ω per sample"
            )));
        }
        let noise = noise.or(a.noise.as_deref());
        if let Some(s) = noise
            && (s.len() != n || s.iter().any(|v| !(*v > 0.0 && v.is_finite())))
        {
            return Err(ArrayError::Input(
                "the noise levels must be one positive number per sensor".into(),
            ));
        }
        let sensors = a.layout.sensors();
        let unit = a.unit_index();
        Ok(Self {
            weight: sensors
                .iter()
                .enumerate()
                .map(|(j, s)| s.scale().abs() / noise.map_or(1.0, |v| v[j]))
                .collect(),
            dir: sensors.iter().map(|s| s.direction()).collect(),
            lever: sensors.iter().map(|s| s.lever()).collect(),
            form: sensors.iter().map(|s| s.quadratic_form()).collect(),
            bias: sensors.iter().map(|s| s.bias()).collect(),
            scale: sensors.iter().map(|s| s.scale()).collect(),
            units: unit.iter().max().map_or(0, |m| m + 1),
            unit,
        })
    }

    /// Number of sensors.
    pub fn len(&self) -> usize {
        self.dir.len()
    }

    /// Whether there are no sensors.
    pub fn is_empty(&self) -> bool {
        self.dir.is_empty()
    }

    /// Calibrated outputs `p_j = (y_j − b_j)/k_j`.
    pub fn calibrate(&self, y: &[f64]) -> Vec<f64> {
        y.iter()
            .zip(self.bias.iter().zip(&self.scale))
            .map(|(y, (b, k))| (y - b) / k)
            .collect()
    }

    /// The projected weighted cost of calibrated outputs `p` at `Ω` without timing
    /// (`σ_L`, `Ω̇` free): `recon::ml`'s cost.
    pub fn projected_cost(&self, p: &[f64], omega: &Vec3) -> f64 {
        fixed_sample_cost(self, p, omega, &Vec3::zeros(), None, false)
    }

    /// Raw outputs `y` with the timing terms of a fit removed:
    /// `y_j − k_j δ_u (s_j·σ̇_L + c_j·Ω̈ + 2ΩᵀM_jΩ̇)`, what the array would read had every unit
    /// sampled at the mean instant (to first order in `δ`).
    pub fn remove_timing(&self, y: &[f64], delta: &[f64], fit: &SampleFit) -> Vec<f64> {
        let (w, wd) = (fit.motion.ang_rate, fit.motion.ang_accel);
        let (fd, wdd) = fit.rates;
        y.iter()
            .enumerate()
            .map(|(j, yj)| {
                let term = self.dir[j].dot(&fd)
                    + self.lever[j].dot(&wdd)
                    + 2.0 * w.dot(&(self.form[j] * wd));
                yj - self.scale[j] * delta[self.unit[j]] * term
            })
            .collect()
    }

    /// Weighted `H` (`N×6`), with the timing columns (`N×12`) when `delta` is given.
    pub fn h(&self, delta: Option<&[f64]>) -> DMatrix<f64> {
        let n = self.len();
        let k = if delta.is_some() { 12 } else { 6 };
        DMatrix::from_fn(n, k, |j, c| {
            let base = if c % 6 < 3 {
                self.dir[j][c % 3]
            } else {
                self.lever[j][c % 3]
            };
            let d = if c >= 6 {
                delta.map_or(0.0, |d| d[self.unit[j]])
            } else {
                1.0
            };
            self.weight[j] * base * d
        })
    }
}

/// An orthonormal basis of the column space of `h` (thin SVD, columns below `1e-9` of the
/// largest singular value dropped: equal offsets make the timing columns dependent), or
/// `None` when the rank is below 6 (`σ_L`, `Ω̇` not separable). (nalgebra's SVD is accurate
/// here, unlike on the solves of module `lsq`: over the crate's tests, 112 948 calls, the kept
/// columns are orthonormal to 3.1e-15 and span `H` to 2.2e-15 relative, `‖H − UUᵀH‖`.)
fn basis(h: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let svd = h.clone().svd(true, false);
    let u = svd.u?;
    let s = svd.singular_values;
    let max = s.max();
    let keep: Vec<usize> = (0..s.len()).filter(|&i| s[i] > 1e-9 * max).collect();
    if keep.len() < 6 {
        return None;
    }
    Some(DMatrix::from_fn(h.nrows(), keep.len(), |i, k| {
        u[(i, keep[k])]
    }))
}

fn project_out(q: &DMatrix<f64>, v: &DVector<f64>) -> DVector<f64> {
    v - q * (q.transpose() * v)
}

/// One sample solved with given offsets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleFit {
    /// The motion `(σ_L, Ω̇, Ω)`.
    pub motion: kinematics::Motion,
    /// Projected weighted cost.
    pub cost: f64,
    /// `(σ̇_L, Ω̈)` of the timing columns (zero without offsets; minimum-norm where the
    /// offsets make them dependent).
    pub rates: (Vec3, Vec3),
}

/// Solves one sample of calibrated outputs `p` for `Ω` from `start`, with per-unit offsets
/// `delta` (s; `None`: none) and `Ω̇` of the previous iterate for the second-order term.
pub fn solve_sample(
    model: &ArrayModel,
    p: &[f64],
    delta: Option<&[f64]>,
    ang_accel_prev: Option<Vec3>,
    start: Vec3,
) -> Option<SampleFit> {
    let n = model.len();
    let h = model.h(delta);
    let q1 = basis(&h)?;
    // Data side: W (p − second-order term at the start).
    let data = |omega: &Vec3| -> DVector<f64> {
        DVector::from_fn(n, |j, _| {
            let mut v = p[j] - omega.dot(&(model.form[j] * omega));
            if let (Some(d), Some(a)) = (delta, ang_accel_prev) {
                v -= d[model.unit[j]] * 2.0 * omega.dot(&(model.form[j] * a));
            }
            model.weight[j] * v
        })
    };
    let resid = |omega: &Vec3| project_out(&q1, &data(omega));
    let mut omega = start;
    let mut e = resid(&omega);
    let mut cost = e.norm_squared();
    let mut lambda = 1e-4;
    for _ in 0..40 {
        // Jacobian of the projected residual (the second-order term's Ω-dependence is kept).
        let mut jm = DMatrix::zeros(n, 3);
        for j in 0..n {
            let mut g = model.form[j] * omega * 2.0;
            if let (Some(d), Some(a)) = (delta, ang_accel_prev) {
                g += model.form[j] * a * (2.0 * d[model.unit[j]]);
            }
            for c in 0..3 {
                jm[(j, c)] = -model.weight[j] * g[c];
            }
        }
        let jp = &jm - &q1 * (q1.transpose() * &jm);
        let jtj = jp.transpose() * &jp;
        let jte = jp.transpose() * &e;
        let mut accepted = false;
        for _ in 0..12 {
            let mut a = jtj.clone();
            for i in 0..3 {
                a[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
            }
            let Some(step) = a.lu().solve(&(-&jte)) else {
                lambda *= 10.0;
                continue;
            };
            let cand = omega + Vec3::new(step[0], step[1], step[2]);
            let ec = resid(&cand);
            let cc = ec.norm_squared();
            if cc < cost {
                let small = step.norm() <= 1e-10 * cand.norm().max(1.0);
                omega = cand;
                e = ec;
                cost = cc;
                lambda = (lambda * 0.2).max(1e-12);
                accepted = true;
                if small {
                    return Some(finish(model, &q1, &h, &data(&omega), omega, cost));
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            break;
        }
    }
    Some(finish(model, &q1, &h, &data(&omega), omega, cost))
}

fn finish(
    _model: &ArrayModel,
    _q1: &DMatrix<f64>,
    h: &DMatrix<f64>,
    d: &DVector<f64>,
    omega: Vec3,
    cost: f64,
) -> SampleFit {
    // x = H⁺ d by Householder QR (minimum norm where the timing columns are dependent: the
    // SVD, `lsq::LeastSquares`); σ_L and Ω̇ are determined whenever H's first six columns are
    // independent. (nalgebra's SVD left ‖Hᵀr‖ at up to 5e-13 of its scale here, QR 2e-16.)
    let x = LeastSquares::new(h, 1e-9).solve(d);
    let rates = if x.len() >= 12 {
        (Vec3::new(x[6], x[7], x[8]), Vec3::new(x[9], x[10], x[11]))
    } else {
        (Vec3::zeros(), Vec3::zeros())
    };
    SampleFit {
        motion: kinematics::Motion::new(
            Vec3::new(x[0], x[1], x[2]),
            Vec3::new(x[3], x[4], x[5]),
            omega,
        ),
        cost,
        rates,
    }
}

/// The offsets `δ_u(n) = mean_v a_v(n) − a_u(n)` of the units at host sample `n` from their
/// clocks with phase tracks `phase(u, n)` (cycles).
pub fn offsets_at(clocks: &[ClockModel], phase: impl Fn(usize, f64) -> f64, n: f64) -> Vec<f64> {
    let ages: Vec<f64> = clocks
        .iter()
        .enumerate()
        .map(|(u, c)| {
            let x = phase(u, n) + c.beat * n;
            c.period * (x - x.floor())
        })
        .collect();
    let mean = common_offset(&ages);
    ages.iter().map(|a| mean - a).collect()
}

/// The common part of a row of per-unit times (s): their mean over the units (0 for none).
/// Offsets are relative to it ([`offsets_at`], and a timing table's rows, which
/// `estimator::Timing::Table` centres).
pub fn common_offset(offsets: &[f64]) -> f64 {
    if offsets.is_empty() {
        0.0
    } else {
        offsets.iter().sum::<f64>() / offsets.len() as f64
    }
}

/// The normalised offset pattern of one window, its weight and its metric (see the module
/// doc, step 2).
#[derive(Clone, Debug)]
pub struct WindowPattern {
    /// Host sample index of the window's centre.
    pub center: f64,
    /// `d`, `Σd = 0`, `|d| = 1` (one entry per unit).
    pub pattern: Vec<f64>,
    /// The weighted cost the pattern explains.
    pub weight: f64,
    /// `G = AᵀA` (`U×U`, row-major): the curvature of the window's cost in the offsets at
    /// the fitted per-sample rates. Units the data barely separate (two triads at nearly the
    /// same position see nearly the same field) have a weak direction in `G`, along which the
    /// fitted pattern is noise; the match ([`pattern_match`]) measures in `G`.
    pub metric: Vec<f64>,
    /// `G d`.
    gd: Vec<f64>,
    /// `dᵀ G d`.
    dgd: f64,
}

impl WindowPattern {
    /// A pattern with its metric (`None`: the centring projector `I − 11ᵀ/U`, under which
    /// the match is the plain squared cosine).
    pub fn new(center: f64, pattern: Vec<f64>, weight: f64, metric: Option<Vec<f64>>) -> Self {
        let u = pattern.len();
        let metric = metric.unwrap_or_else(|| {
            (0..u * u)
                .map(|i| f64::from(u8::from(i / u == i % u)) - 1.0 / u as f64)
                .collect()
        });
        let gd: Vec<f64> = (0..u)
            .map(|r| (0..u).map(|c| metric[r * u + c] * pattern[c]).sum())
            .collect();
        let dgd = gd.iter().zip(&pattern).map(|(a, b)| a * b).sum();
        Self {
            center,
            pattern,
            weight,
            metric,
            gd,
            dgd,
        }
    }
}

/// Patterns of consecutive windows of [`WINDOW`] samples over calibrated outputs `p` with
/// the no-timing `Ω` per sample (`omega`); `index[i]` is the host sample number of row `i`.
pub fn window_patterns(
    model: &ArrayModel,
    p: &[Vec<f64>],
    omega: &[Vec3],
    index: &[f64],
) -> Vec<WindowPattern> {
    let n = model.len();
    let u = model.units;
    let h = model.h(None);
    let Some(q0) = basis(&h) else {
        return Vec::new();
    };
    let mut prev: Vec<f64> = (0..u).map(|k| (k as f64 * 1.7).sin()).collect();
    center_normalise(&mut prev);
    let centred = centred_basis(u);
    let mut out = Vec::new();
    for start in (0..p.len().saturating_sub(WINDOW - 1)).step_by(WINDOW) {
        let rows: Vec<DVector<f64>> = (start..start + WINDOW)
            .map(|i| {
                let d = DVector::from_fn(n, |j, _| {
                    model.weight[j] * (p[i][j] - omega[i].dot(&(model.form[j] * omega[i])))
                });
                project_out(&q0, &d)
            })
            .collect();
        let base: f64 = rows.iter().map(|r| r.norm_squared()).sum();
        // A window the no-timing model already explains to its noise level (χ² of about
        // N − 6 per sample when weighted) holds no timing signal: skip the fit.
        if base < 4.0 * (WINDOW * (n - 6)) as f64 {
            continue;
        }
        let mut delta = prev.clone();
        let mut explained = 0.0;
        let mut metric = Vec::new();
        for _ in 0..8 {
            // z per sample for fixed δ: min |P r − P D_δ H z|².
            let mut a = DMatrix::zeros(WINDOW * n, u);
            let dh = DMatrix::from_fn(n, 6, |j, c| h[(j, c)] * delta[model.unit[j]]);
            let pdh = &dh - &q0 * (q0.transpose() * &dh);
            let mut rhs = DVector::zeros(WINDOW * n);
            let mut left = 0.0;
            // One factorisation for the window's samples (they share `P D_δ H`).
            let pdh_ls = LeastSquares::new(&pdh, 1e-12);
            for (w, r) in rows.iter().enumerate() {
                let z = pdh_ls.solve(r);
                left += (r - &pdh * &z).norm_squared();
                // For fixed z: columns per unit of P diag(H z) E.
                let hz = &h * &z;
                let mut cols = DMatrix::zeros(n, u);
                for j in 0..n {
                    cols[(j, model.unit[j])] = hz[j];
                }
                let pc = &cols - &q0 * (q0.transpose() * &cols);
                a.view_mut((w * n, 0), (n, u)).copy_from(&pc);
                rhs.rows_mut(w * n, n).copy_from(r);
            }
            explained = base - left;
            let g = a.transpose() * &a;
            metric = (0..u * u).map(|i| g[(i / u, i % u)]).collect();
            // `A 1 = P H z = 0` (a common offset is a common `σ̇_L`): the pattern is solved on
            // the centred subspace `δ = B y`, where `A B` has full column rank unless the data
            // do not separate the units.
            let sol = &centred * LeastSquares::new(&(&a * &centred), 1e-9).solve(&rhs);
            let mut next: Vec<f64> = sol.iter().copied().collect();
            if !center_normalise(&mut next) {
                break;
            }
            // Keep the sign continuous with the previous window.
            let dot: f64 = next.iter().zip(&prev).map(|(a, b)| a * b).sum();
            if dot < 0.0 {
                next.iter_mut().for_each(|v| *v = -*v);
            }
            delta = next;
        }
        out.push(WindowPattern::new(
            (index[start] + index[start + WINDOW - 1]) / 2.0,
            delta.clone(),
            explained.max(0.0),
            (metric.len() == u * u).then_some(metric),
        ));
        prev = delta;
    }
    out
}

fn center_normalise(v: &mut [f64]) -> bool {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    v.iter_mut().for_each(|x| *x -= m);
    let nrm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(nrm > 0.0 && nrm.is_finite()) {
        return false;
    }
    v.iter_mut().for_each(|x| *x /= nrm);
    true
}

/// The weighted Fourier coefficient of `d_u² − mean` at `freq` (cycles per host sample).
pub fn coefficient(patterns: &[WindowPattern], u: usize, freq: f64) -> (f64, f64) {
    let wsum: f64 = patterns.iter().map(|p| p.weight).sum();
    if wsum <= 0.0 {
        return (0.0, 0.0);
    }
    let mean = patterns
        .iter()
        .map(|p| p.weight * p.pattern[u].powi(2))
        .sum::<f64>()
        / wsum;
    let (mut re, mut im) = (0.0, 0.0);
    for p in patterns {
        let v = p.weight * (p.pattern[u].powi(2) - mean);
        let a = -2.0 * std::f64::consts::PI * freq * p.center;
        re += v * a.cos();
        im += v * a.sin();
    }
    (re / wsum, im / wsum)
}

/// Phase tracks per unit: `(block centre, phase)` pairs, unwrapped, for signed beats.
#[derive(Clone, Debug, PartialEq)]
pub struct PhaseTrack {
    /// Block centres (host sample index).
    pub at: Vec<f64>,
    /// Phase (cycles) per unit at each block centre.
    pub phase: Vec<Vec<f64>>,
}

impl PhaseTrack {
    /// The phase of unit `u` at host sample `n` (linear interpolation, held at the ends).
    pub fn phase(&self, u: usize, n: f64) -> f64 {
        let (at, ph) = (&self.at, &self.phase[u]);
        if at.is_empty() {
            return 0.0;
        }
        if n <= at[0] {
            return ph[0];
        }
        if n >= at[at.len() - 1] {
            return ph[at.len() - 1];
        }
        let k = at.partition_point(|&x| x <= n) - 1;
        let f = (n - at[k]) / (at[k + 1] - at[k]);
        ph[k] + f * (ph[k + 1] - ph[k])
    }
}

/// Tracks the phases of units with known signed beats, at block centres every [`BLOCK`]/2
/// host samples, each from the windows within `max(BLOCK, 2/|s_u|)` samples around it (at
/// least two beat cycles: a shorter span biases the Fourier coefficient); block centres whose
/// windows explain less than a tenth of the mean are bridged by interpolation. Without any
/// informative block the `fallback` phases are held.
pub fn track_phases(patterns: &[WindowPattern], beats: &[f64], fallback: &[f64]) -> PhaseTrack {
    let u = beats.len();
    let held = || PhaseTrack {
        at: vec![0.0],
        phase: fallback.iter().map(|p| vec![*p]).collect(),
    };
    if patterns.is_empty() {
        return held();
    }
    let first = patterns[0].center;
    let last = patterns[patterns.len() - 1].center;
    let step = (BLOCK / 2) as f64;
    let total: f64 = patterns.iter().map(|p| p.weight).sum();
    let per_sample = total / (last - first + WINDOW as f64);
    let mut centres = Vec::new();
    let mut c = first + step;
    while c < last {
        centres.push(c);
        c += step;
    }
    if centres.is_empty() {
        centres.push(0.5 * (first + last));
    }
    let mut at = Vec::new();
    let mut phase = vec![Vec::new(); u];
    for &c in &centres {
        let half = BLOCK as f64 / 2.0;
        let lo = patterns.partition_point(|p| p.center < c - half);
        let hi = patterns.partition_point(|p| p.center < c + half);
        let w: f64 = patterns[lo..hi].iter().map(|p| p.weight).sum();
        if w < 0.1 * per_sample * BLOCK as f64 {
            continue;
        }
        at.push(c);
        for k in 0..u {
            let span = (2.0 / beats[k].abs().max(1e-6)).clamp(BLOCK as f64, 8.0 * BLOCK as f64);
            let lo = patterns.partition_point(|p| p.center < c - span / 2.0);
            let hi = patterns.partition_point(|p| p.center < c + span / 2.0);
            let (re, im) = coefficient(&patterns[lo..hi], k, beats[k]);
            phase[k].push(im.atan2(re) / (2.0 * std::f64::consts::PI));
        }
    }
    if at.is_empty() {
        return held();
    }
    for ph in &mut phase {
        for i in 1..ph.len() {
            let d = ph[i] - ph[i - 1];
            ph[i] -= d.round();
        }
    }
    PhaseTrack { at, phase }
}

/// The clocks of a calibration record.
#[derive(Clone, Debug)]
pub struct ClockFit {
    /// One clock per unit (phase at host sample 0).
    pub clocks: Vec<ClockModel>,
    /// The phase tracks on the calibration record.
    pub track: PhaseTrack,
    /// 1-σ of the beats (from the width of the periodogram peak), cycles per sample.
    pub beat_sigma: Vec<f64>,
    /// 1-σ of the period, s (curvature of the cost).
    pub period_sigma: f64,
    /// Mean projected cost per sample without and with the offsets.
    pub cost: (f64, f64),
    /// The decisions between distinct maxima, in standard errors (`None`: not assessed by
    /// the route). A margin below [`AMBIGUOUS`] says that the data do not separate the choice
    /// from its runner-up: the result may flip between them on a change of the input at the
    /// noise level (and, when the margin is at the rounding level, on rounding).
    pub margin: Option<Margins>,
}

/// Margins below this many standard errors mark a decision as ambiguous.
pub const AMBIGUOUS: f64 = 3.0;

/// The margins of the clock fit's decisions (module doc, step 4).
#[derive(Clone, Debug, PartialEq)]
pub struct Margins {
    /// The fitted clocks against the best distinct maximum reached from the other starts of
    /// the fit ([`PatternFit::joint`]).
    pub joint: f64,
    /// Per unit: the match of the fitted `(beat, phase)` over the best distinct local maximum
    /// of the same unit with the others held (a beat more than one peak width away, or a phase
    /// at the centre of the record more than a quarter cycle away, refined continuously), in
    /// standard errors of the difference of the weighted mean over the windows.
    pub beat: Vec<f64>,
    /// The cost of the chosen global sign against the other sign, in standard errors of the
    /// difference of the mean over the scoring samples.
    pub sign: f64,
}

impl Margins {
    /// The units whose beat decision is ambiguous (margin below [`AMBIGUOUS`]; every unit
    /// when the joint decision is).
    pub fn ambiguous_units(&self) -> Vec<usize> {
        (0..self.beat.len())
            .filter(|&k| !(self.beat[k] >= AMBIGUOUS && self.joint >= AMBIGUOUS))
            .collect()
    }

    /// Whether the global sign is ambiguous.
    pub fn ambiguous_sign(&self) -> bool {
        self.sign.is_nan() || self.sign < AMBIGUOUS
    }
}

/// The projected cost of one sample at a fixed `Ω` (and `Ω̇` for the second-order term).
fn fixed_sample_cost(
    model: &ArrayModel,
    p: &[f64],
    omega: &Vec3,
    ang_accel: &Vec3,
    delta: Option<&[f64]>,
    second_order: bool,
) -> f64 {
    let n = model.len();
    let h = model.h(delta);
    let Some(q1) = basis(&h) else {
        return f64::INFINITY;
    };
    let d = DVector::from_fn(n, |j, _| {
        let mut v = p[j] - omega.dot(&(model.form[j] * omega));
        if second_order && let Some(delta) = delta {
            v -= delta[model.unit[j]] * 2.0 * omega.dot(&(model.form[j] * ang_accel));
        }
        model.weight[j] * v
    });
    project_out(&q1, &d).norm_squared()
}

/// Mean cost of the timing-aware model at the no-timing `Ω` on the picked samples (the direct
/// route, against which the tests check [`SecondOrder`]).
#[cfg(test)]
#[allow(clippy::too_many_arguments)]
fn fixed_cost(
    model: &ArrayModel,
    p: &[Vec<f64>],
    omega: &[Vec3],
    accel: &[Vec3],
    index: &[f64],
    pick: &[usize],
    clocks: &[ClockModel],
    track: &PhaseTrack,
    second_order: bool,
) -> f64 {
    let mut s = 0.0;
    for &i in pick {
        let d = offsets_at(clocks, |u, n| track.phase(u, n), index[i]);
        s += fixed_sample_cost(model, &p[i], &omega[i], &accel[i], Some(&d), second_order);
    }
    s / pick.len().max(1) as f64
}

/// Estimates each unit's clock from the accelerometers alone (module doc, steps 2–5) on
/// calibrated outputs `p` with the no-timing solution (`omega`, `accel` = `Ω̇` per sample);
/// `index` is the host sample number of each row, `nominal_period` the starting `T`.
pub fn estimate_clocks(
    model: &ArrayModel,
    p: &[Vec<f64>],
    omega: &[Vec3],
    ang_accel: &[Vec3],
    index: &[f64],
    nominal_period: f64,
    fit_period: bool,
) -> Result<ClockFit, ArrayError> {
    let u = model.units;
    if u < 2 {
        return Err(ArrayError::Degenerate(
            "one unit: relative sampling offsets need at least two units".into(),
        ));
    }
    let patterns = window_patterns(model, p, omega, index);
    if patterns.len() < 50 {
        return Err(ArrayError::Input(format!(
            "{} windows of {WINDOW} samples: too short a record to estimate the clocks",
            patterns.len()
        )));
    }
    let (candidates, beat_sigma) = periodogram_candidates(&patterns, u)?;
    // Signed beats and phases by the direct match of the sawtooth model to the patterns of the
    // moving part, from the strongest peaks.
    let mean_w = patterns.iter().map(|p| p.weight).sum::<f64>() / patterns.len() as f64;
    let moving: Vec<WindowPattern> = patterns
        .iter()
        .filter(|p| p.weight >= 0.1 * mean_w)
        .cloned()
        .collect();
    let start: Vec<f64> = candidates.iter().map(|c| c[0]).collect();
    let PatternFit {
        beats,
        phases: phases0,
        joint,
        ..
    } = fit_pattern_clocks_candidates(&moving, &start, &candidates, STARTS);
    let base_track = track_phases_fit(&patterns, &beats, &phases0);
    // Score on the most excited samples, Ω held at the no-timing solution.
    let mut order: Vec<usize> = (0..p.len()).collect();
    let excitation: Vec<f64> = (0..p.len())
        .map(|i| ang_accel[i].norm() + omega[i].norm_squared())
        .collect();
    order.sort_by(|&a, &b| excitation[b].total_cmp(&excitation[a]));
    let mut pick: Vec<usize> = order.into_iter().take(SCORE_SAMPLES).collect();
    pick.sort_unstable();
    let scoring = SecondOrder::new(
        model,
        p,
        omega,
        ang_accel,
        &pick,
        &beats,
        &base_track,
        index,
        nominal_period,
    )?;
    let PeriodChoice {
        sign,
        period,
        other: other_period,
        curvature,
    } = scoring.choose(nominal_period, fit_period);
    let t_of = |sign: f64, period: f64| sign * period / nominal_period;
    let (keep, flip) = (
        scoring.mean(t_of(sign, period)),
        scoring.mean(t_of(-sign, other_period)),
    );
    // A period held at its nominal value has no 1-σ of its own (0); the cost is a χ² sum per
    // sample when weighted.
    let curv = curvature * pick.len() as f64;
    let period_sigma = if !fit_period {
        0.0
    } else if curv > 0.0 {
        (2.0 / curv).sqrt()
    } else {
        f64::INFINITY
    };
    let mut track = base_track.clone();
    track
        .phase
        .iter_mut()
        .for_each(|ph| ph.iter_mut().for_each(|v| *v *= sign));
    let clocks: Vec<ClockModel> = (0..u)
        .map(|k| ClockModel {
            period,
            beat: sign * beats[k],
            phase: track.phase(k, 0.0),
        })
        .collect();
    let zero = {
        let mut s = 0.0;
        for &i in &pick {
            s += fixed_sample_cost(model, &p[i], &omega[i], &ang_accel[i], None, false);
        }
        s / pick.len() as f64
    };
    // The margins of the decisions: each unit's beat against its runner-up maximum, the sign
    // against the other sign (per-sample costs at the chosen period and at the other sign's).
    let chosen = scoring.per_sample(t_of(sign, period));
    let other = scoring.per_sample(t_of(-sign, other_period));
    let ones = vec![1.0; pick.len()];
    let margin = Margins {
        joint,
        beat: pattern_margins(&moving, &beats, &phases0),
        sign: margin_z(&other, &chosen, &ones),
    };
    Ok(ClockFit {
        clocks,
        track,
        beat_sigma,
        period_sigma,
        cost: (zero, keep.min(flip)),
        margin: Some(margin),
    })
}

/// Per unit the [`CANDIDATES`] strongest peaks of the periodogram of `d_u²` (module doc,
/// step 3), strongest first, each refined by a parabola through its neighbours, and the main
/// peak's half width at half maximum as a 1-σ scale of the beat.
fn periodogram_candidates(
    patterns: &[WindowPattern],
    u: usize,
) -> Result<(Vec<Vec<f64>>, Vec<f64>), ArrayError> {
    // Periodogram per unit over (0, 1/(2·WINDOW)) cycles per sample: the patterns are
    // sampled once per window, so a faster beat would alias.
    let span = patterns[patterns.len() - 1].center - patterns[0].center;
    let df = 0.25 / span.max(1.0);
    let nf = (0.5 / WINDOW as f64 / df) as usize;
    let mut candidates: Vec<Vec<f64>> = vec![Vec::new(); u];
    let mut beat_sigma = vec![0.0; u];
    for k in 0..u {
        let power: Vec<f64> = (1..nf)
            .map(|i| {
                let (re, im) = coefficient(patterns, k, i as f64 * df);
                re * re + im * im
            })
            .collect();
        // Local maxima, strongest first, each refined by a parabola through its neighbours.
        let mut peaks: Vec<(usize, f64)> = (1..power.len().saturating_sub(1))
            .filter(|&i| power[i] >= power[i - 1] && power[i] >= power[i + 1])
            .map(|i| (i, power[i]))
            .collect();
        peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
        for &(i, pmax) in peaks.iter().take(CANDIDATES) {
            let (a, b, c) = (power[i - 1], pmax, power[i + 1]);
            let den = a - 2.0 * b + c;
            let shift = if den < 0.0 { 0.5 * (a - c) / den } else { 0.0 };
            candidates[k].push((i + 1) as f64 * df + shift * df);
        }
        if candidates[k].is_empty() {
            return Err(ArrayError::Degenerate(format!(
                "unit {}: no beat found in the offset patterns",
                k + 1
            )));
        }
        // Half width at half maximum of the main peak as its 1-σ scale.
        let (best, pmax) = peaks[0];
        let mut w = 1;
        while best >= w
            && best + w < power.len()
            && power[best - w].max(power[best + w]) > pmax / 2.0
        {
            w += 1;
        }
        beat_sigma[k] = w as f64 * df / 2.0;
    }
    Ok((candidates, beat_sigma))
}

/// The model cost with the second-order term on the scoring samples as a function of the
/// scale of the offsets (module doc, step 4). With the beats and the phase track fixed, the
/// offsets of a sign `±` and a period `T` are `δ = t·δ⁰`, `t = ±T/T₀`, where `δ⁰` are those of
/// the sign `+` and the nominal period `T₀` (`T·frac(−x) = T − T·frac(x)`: the flipped sign
/// reverses every age about the mean, so `δ → −δ`). The timing columns `δ_u s_jᵀ`, `δ_u c_jᵀ`
/// span the same space for every `t ≠ 0`, so the projector `P = I − Q₁Q₁ᵀ` does not depend on
/// `t`, and only the second-order term `δ_u·2ΩᵀM_jΩ̇` does, linearly: per sample the cost is
/// `‖r_i − t v_i‖²` with `r_i = P W (p − ΩᵀMΩ)` and `v_i = P W (2δ⁰_u ΩᵀM_jΩ̇)`, a
/// convex quadratic in `t` on the whole line. Its minimiser is `t* = Σ v_i·r_i / Σ |v_i|²`;
/// over `T ∈ [0.2, 3]·T₀` per sign the best is `t*` clamped to the sign's interval, and of
/// the two the lower. (Before, a golden section per sign on the cost searched the same
/// quadratic: its end lies on a lattice of 2³⁰ points fixed by the comparisons, so the
/// chosen period was a step function of the data with steps of `1.5·10⁻⁶ T₀`, and it took
/// 64 evaluations of the cost per sign.)
struct SecondOrder {
    /// `r_i`.
    r: Vec<DVector<f64>>,
    /// `v_i`.
    v: Vec<DVector<f64>>,
}

/// The period and the global sign chosen by [`SecondOrder::choose`].
struct PeriodChoice {
    /// `±1`.
    sign: f64,
    /// `T`, s.
    period: f64,
    /// The best period of the other sign, s.
    other: f64,
    /// The second derivative of the mean cost in `T` (s⁻²), at any `T`.
    curvature: f64,
}

impl SecondOrder {
    /// `r_i`, `v_i` on the samples `pick` for the clocks of `beats` (sign `+`), the phases of
    /// `track` and the period `nominal`.
    #[allow(clippy::too_many_arguments)]
    fn new(
        model: &ArrayModel,
        p: &[Vec<f64>],
        omega: &[Vec3],
        ang_accel: &[Vec3],
        pick: &[usize],
        beats: &[f64],
        track: &PhaseTrack,
        index: &[f64],
        nominal: f64,
    ) -> Result<Self, ArrayError> {
        let clocks: Vec<ClockModel> = beats
            .iter()
            .map(|&beat| ClockModel {
                period: nominal,
                beat,
                phase: 0.0,
            })
            .collect();
        let n = model.len();
        let (mut r, mut v) = (
            Vec::with_capacity(pick.len()),
            Vec::with_capacity(pick.len()),
        );
        for &i in pick {
            let d = offsets_at(&clocks, |u, m| track.phase(u, m), index[i]);
            let Some(q1) = basis(&model.h(Some(&d))) else {
                return Err(ArrayError::Degenerate(format!(
                    "sample {i}: σ_L and Ω̇ are not separable on the array (rank of H below 6)"
                )));
            };
            let (w, wd) = (omega[i], ang_accel[i]);
            let data = DVector::from_fn(n, |j, _| {
                model.weight[j] * (p[i][j] - w.dot(&(model.form[j] * w)))
            });
            let second = DVector::from_fn(n, |j, _| {
                model.weight[j] * d[model.unit[j]] * 2.0 * w.dot(&(model.form[j] * wd))
            });
            r.push(project_out(&q1, &data));
            v.push(project_out(&q1, &second));
        }
        Ok(Self { r, v })
    }

    /// Per sample, the cost at scale `t`.
    fn per_sample(&self, t: f64) -> Vec<f64> {
        self.r
            .iter()
            .zip(&self.v)
            .map(|(r, v)| (r - v * t).norm_squared())
            .collect()
    }

    /// The mean cost at scale `t`.
    fn mean(&self, t: f64) -> f64 {
        self.per_sample(t).iter().sum::<f64>() / self.r.len().max(1) as f64
    }

    /// The sign and the period of the lowest cost (`fit_period`: over `[0.2, 3]·nominal` per
    /// sign; else at `nominal`). Where the second-order term vanishes on every sample the cost
    /// does not depend on `t`: the nominal period and the sign `+` are kept (with zero
    /// curvature, an infinite 1-σ, and a zero margin of the sign).
    fn choose(&self, nominal: f64, fit_period: bool) -> PeriodChoice {
        let a: f64 = self.v.iter().map(|v| v.norm_squared()).sum();
        let b: f64 = self.r.iter().zip(&self.v).map(|(r, v)| r.dot(v)).sum();
        let curvature = 2.0 * a / self.r.len().max(1) as f64 / (nominal * nominal);
        let (plus, minus) = if fit_period && a > 0.0 && (b / a).is_finite() {
            let t = b / a;
            (t.clamp(0.2, 3.0), (-t).clamp(0.2, 3.0))
        } else {
            (1.0, 1.0)
        };
        let (keep, flip) = (self.mean(plus), self.mean(-minus));
        if flip < keep {
            PeriodChoice {
                sign: -1.0,
                period: minus * nominal,
                other: plus * nominal,
                curvature,
            }
        } else {
            PeriodChoice {
                sign: 1.0,
                period: plus * nominal,
                other: minus * nominal,
                curvature,
            }
        }
    }
}

/// Largest beat the pattern fit considers, cycles per host sample (below the windows'
/// Nyquist of `1/(2·WINDOW)`).
pub const MAX_BEAT: f64 = 0.1;

/// Per window, what the units other than `k` contribute to the match of a pattern `d` with
/// the model offsets `δ̂ = f̄ − f` (`f_v = frac(φ_v + s_v n)`): `Σ_{v≠k} f_v (Gd)_v`,
/// `Σ_{v,w≠k} f_v G_vw f_w` and `Σ_{v≠k} G_kv f_v`. `G1 = 0` (a common shift of the offsets
/// is a common `σ̇_L`, projected out), so the centring of `δ̂` drops out of every product.
fn others(p: &WindowPattern, beats: &[f64], phases: &[f64], k: usize) -> (f64, f64, f64) {
    let u = beats.len();
    let f: Vec<f64> = (0..u)
        .map(|v| {
            if v == k {
                0.0
            } else {
                let x = phases[v] + beats[v] * p.center;
                x - x.floor()
            }
        })
        .collect();
    let (mut fg, mut ff, mut gk) = (0.0, 0.0, 0.0);
    for v in 0..u {
        if v == k {
            continue;
        }
        fg += f[v] * p.gd[v];
        let row = &p.metric[v * u..(v + 1) * u];
        ff += f[v] * row.iter().zip(&f).map(|(g, x)| g * x).sum::<f64>();
        gk += p.metric[k * u + v] * f[v];
    }
    (fg, ff, gk)
}

/// The squared cosine in the metric `G` between a window's pattern `d` and the model offsets
/// when unit `k` reads `f` (with [`others`] `o`): `(δ̂ᵀGd)² / (δ̂ᵀGδ̂ · dᵀGd)`, the share of
/// the window's explainable timing cost that the model's offsets explain.
fn cos2(o: (f64, f64, f64), p: &WindowPattern, k: usize, f: f64) -> f64 {
    let u = p.pattern.len();
    let num = o.0 + f * p.gd[k];
    let den = (o.1 + 2.0 * f * o.2 + p.metric[k * u + k] * f * f) * p.dgd;
    if den > 1e-12 * p.dgd.abs().max(1e-300) && den > 0.0 {
        num * num / den
    } else {
        0.0
    }
}

/// `x − ⌊x⌋`, bit for bit `x - x.floor()` for `|x| < 2⁵¹` (the caller checks the range):
/// with `M = 1.5·2⁵²`, `x + M` lies in `(2⁵², 2⁵³)`, where the spacing of doubles is 1, so
/// `(x + M) − M` is `x` rounded to the nearest integer, exactly, and `⌊x⌋` is that integer or
/// the one below. Unlike `floor`, which without SSE4.1 is a call to a software floor, it is
/// four operations the compiler vectorises. (For `x = −0` it gives `−0` where `x - x.floor()` gives
/// `+0`: the match is the same, as a zero `f` enters it only through `f·a` added to other terms
/// and through `f²`, so at most the sign of a zero sum differs, and a zero denominator is not
/// counted.)
#[inline(always)]
pub(crate) fn frac_small(x: f64) -> f64 {
    const M: f64 = 6_755_399_441_055_744.0; // 1.5·2⁵²
    let r = (x + M) - M;
    x - (r - if r > x { 1.0 } else { 0.0 })
}

/// Below this magnitude the arguments of [`frac_small`] are summed from (so that the sum is
/// below `2⁵¹`).
pub(crate) const FRAC_SMALL: f64 = 562_949_953_421_312.0; // 2⁴⁹

/// `x - x.floor()` bit for bit ([`frac_small`] where it applies).
#[inline(always)]
fn frac(x: f64) -> f64 {
    if x.abs() < 4.0 * FRAC_SMALL {
        frac_small(x)
    } else {
        x - x.floor()
    }
}

/// The constants of one window's term of the match for unit `k` ([`cos2`] with [`others`]),
/// laid out flat for the grid scans.
#[derive(Clone, Copy, Debug)]
struct UnitTerm {
    /// `n − c`: the window's centre from the instant `c` the phase refers to.
    at: f64,
    weight: f64,
    /// `Σ_{v≠k} f_v (Gd)_v`, `(Gd)_k`.
    fg: f64,
    gdk: f64,
    /// `Σ_{v,w≠k} f_v G_vw f_w`, `Σ_{v≠k} G_kv f_v`, `G_kk`.
    ff: f64,
    gk: f64,
    gkk: f64,
    dgd: f64,
    /// The denominators [`cos2`] counts are above this (positive: `den > 0` follows).
    den_min: f64,
}

impl UnitTerm {
    /// `w·cos²` when unit `k` reads `f`: [`cos2`]'s arithmetic in the same order.
    #[inline(always)]
    fn value(&self, f: f64) -> f64 {
        let num = self.fg + f * self.gdk;
        let den = (self.ff + 2.0 * f * self.gk + self.gkk * f * f) * self.dgd;
        // The quotient is formed whether or not it is kept (no branch: the scans vectorise).
        let q = num * num / den;
        self.weight * if den > self.den_min { q } else { 0.0 }
    }
}

/// The match of unit `k` with the other units held: per window its [`UnitTerm`] (what the
/// other units contribute is computed once, not per trial `(beat, phase)` of unit `k`).
struct UnitMatch {
    terms: Vec<UnitTerm>,
}

impl UnitMatch {
    /// Unit `k` of `patterns` with the others at `beats`, `phases` (at host sample 0); the
    /// trial phases of unit `k` refer to host sample `c`.
    fn new(patterns: &[WindowPattern], beats: &[f64], phases: &[f64], k: usize, c: f64) -> Self {
        let u = beats.len();
        let terms = patterns
            .iter()
            .map(|p| {
                let (fg, ff, gk) = others(p, beats, phases, k);
                UnitTerm {
                    at: p.center - c,
                    weight: p.weight,
                    fg,
                    gdk: p.gd[k],
                    ff,
                    gk,
                    gkk: p.metric[k * u + k],
                    dgd: p.dgd,
                    den_min: 1e-12 * p.dgd.abs().max(1e-300),
                }
            })
            .collect();
        Self { terms }
    }

    /// Per window the weighted terms `w·cos²` at `(beat, phase at c)`.
    fn terms(&self, beat: f64, psi: f64) -> impl Iterator<Item = f64> + '_ {
        self.terms
            .iter()
            .map(move |t| t.value(frac(psi + beat * t.at)))
    }

    /// The match sum at `(beat, phase at c)`.
    fn sum(&self, beat: f64, psi: f64) -> f64 {
        self.terms(beat, psi).sum()
    }

    /// [`UnitMatch::sum`] at coordinate `x` along `along`.
    fn sum_along(&self, along: Along, x: f64) -> f64 {
        match along {
            Along::Beat(psi) => self.sum(x, psi),
            Along::Phase(beat) => self.sum(beat, x),
        }
    }

    /// The match sum at every cell of the grid `beat_grid × phase_grid`, passed to `visit` as
    /// `(beat, phase, sum)` beats outer, phases inner. Each cell's sum runs over the windows in
    /// their order, as [`UnitMatch::sum`] does: the cells' values are [`UnitMatch::sum`]'s bit for
    /// bit (the cells of one beat are accumulated side by side, which the compiler vectorises).
    fn scan(&self, beat_grid: &[f64], phase_grid: &[f64], mut visit: impl FnMut(f64, f64, f64)) {
        let small_phases = phase_grid.iter().all(|p| p.abs() < FRAC_SMALL);
        let mut acc = vec![0.0; phase_grid.len()];
        for &s in beat_grid {
            acc.iter_mut().for_each(|a| *a = 0.0);
            for t in &self.terms {
                let y = s * t.at;
                if small_phases && y.abs() < FRAC_SMALL {
                    for (a, &ph) in acc.iter_mut().zip(phase_grid) {
                        *a += t.value(frac_small(ph + y));
                    }
                } else {
                    for (a, &ph) in acc.iter_mut().zip(phase_grid) {
                        let x = ph + y;
                        *a += t.value(x - x.floor());
                    }
                }
            }
            for (&a, &ph) in acc.iter().zip(phase_grid) {
                visit(s, ph, a);
            }
        }
    }
}

/// The weighted mean squared cosine between the window patterns and the offsets of clocks with
/// signed `beats` and `phases` (at host sample 0): 1 when every pattern is the model's (the
/// period `T` and the global sign do not enter).
pub fn pattern_match(patterns: &[WindowPattern], beats: &[f64], phases: &[f64]) -> f64 {
    let wsum: f64 = patterns.iter().map(|p| p.weight).sum();
    if wsum <= 0.0 {
        return 0.0;
    }
    patterns
        .iter()
        .map(|p| {
            let o = others(p, beats, phases, 0);
            let x = phases[0] + beats[0] * p.center;
            p.weight * cos2(o, p, 0, x - x.floor())
        })
        .sum::<f64>()
        / wsum
}

/// The best `(beat, phase)` of unit `k` on a grid, the others held.
fn best_for_unit(
    patterns: &[WindowPattern],
    beats: &[f64],
    phases: &[f64],
    k: usize,
    beat_grid: &[f64],
    phase_grid: &[f64],
) -> (f64, f64, f64) {
    let mut best = (f64::NEG_INFINITY, beats[k], phases[k]);
    UnitMatch::new(patterns, beats, phases, k, 0.0).scan(beat_grid, phase_grid, |s, ph, sc| {
        if sc > best.0 {
            best = (sc, s, ph);
        }
    });
    best
}

/// Fits every unit's signed beat and phase (at host sample 0) to the window patterns by
/// maximising [`pattern_match`]: coordinate sweeps over the units, each a full grid of beats in
/// `±`[`MAX_BEAT`] (step a quarter cycle over the patterns' span) and 32 phases, then a finer
/// local grid. The model's relative signs of the beats are seen by the match; the global sign
/// (`(s, φ) → (−s, −φ)` negates every offset) and the period are not. Returns the beats, the
/// phases and the match.
pub fn fit_pattern_clocks(patterns: &[WindowPattern], start: &[f64]) -> (Vec<f64>, Vec<f64>, f64) {
    let f = fit_pattern_clocks_starts(patterns, start, STARTS);
    (f.beats, f.phases, f.score)
}

/// Starts of the pattern fit's coordinate sweeps ([`fit_pattern_clocks_starts`]).
pub const STARTS: usize = 3;

/// The pattern fit from several starts, the best kept, with the margin of that decision.
#[derive(Clone, Debug, PartialEq)]
pub struct PatternFit {
    /// Signed beats, cycles per host sample.
    pub beats: Vec<f64>,
    /// Phases at host sample 0, cycles.
    pub phases: Vec<f64>,
    /// The match ([`pattern_match`]).
    pub score: f64,
    /// The match of the best over the best distinct maximum reached from the other starts, in
    /// standard errors of the difference of the weighted mean over the windows (infinite when
    /// every start reached the same maximum, up to the global sign the match does not see).
    pub joint: f64,
}

/// [`fit_pattern_clocks`] from `starts` starts: the start beats with the phases spread as
/// `(k + i/starts)/U` for start `i`. The sweeps' path is a sequence of grid decisions, each
/// taken with the other units where the path has put them; on a match with several maxima of
/// nearly the same height two paths can end on different ones, and which one a single path
/// reaches is then a decision nobody measured. Here every start ends on a continuously refined
/// maximum, and so does the start of `signed_start` from the magnitudes `abs(start)`; the
/// best is kept, moved to a higher maximum while some unit has one with the others held
/// (`climb_alternatives`), and its margin over the best distinct maximum of the starts
/// (the best's own before the climb among them, when the climb moved it) is returned.
pub fn fit_pattern_clocks_starts(
    patterns: &[WindowPattern],
    start: &[f64],
    starts: usize,
) -> PatternFit {
    let candidates: Vec<Vec<f64>> = start.iter().map(|s| vec![s.abs()]).collect();
    fit_pattern_clocks_candidates(patterns, start, &candidates, starts)
}

/// [`fit_pattern_clocks_starts`] with, besides its starts from `start`, the start of
/// `signed_start` from each unit's candidate beat magnitudes `candidates` (strongest
/// first: the periodogram's peaks), and the best maximum then moved to a higher one while a
/// unit has one with the others held (`climb_alternatives`).
pub fn fit_pattern_clocks_candidates(
    patterns: &[WindowPattern],
    start: &[f64],
    candidates: &[Vec<f64>],
    starts: usize,
) -> PatternFit {
    let units = start.len();
    if patterns.len() < 2 || units < 2 {
        return PatternFit {
            beats: start.to_vec(),
            phases: vec![0.0; units],
            score: 0.0,
            joint: 0.0,
        };
    }
    let span = (patterns[patterns.len() - 1].center - patterns[0].center).max(1.0);
    let step = 0.25 / span;
    let c = weighted_centre(patterns);
    let mut fits: Vec<(Vec<f64>, Vec<f64>, f64)> = (0..starts.max(1))
        .map(|i| {
            let mut beats = start.to_vec();
            // The units spread (a common zero would make δ̂ vanish).
            let mut phases: Vec<f64> = (0..units)
                .map(|k| (k as f64 + i as f64 / starts.max(1) as f64) / units as f64)
                .collect();
            coordinate_sweeps(&mut beats, &mut phases, step, 1e-6, &|b, p, k, bg, pg| {
                best_for_unit(patterns, b, p, k, bg, pg)
            });
            refine_clocks(patterns, &mut beats, &mut phases, step);
            let m = pattern_match(patterns, &beats, &phases);
            (beats, phases, m)
        })
        .collect();
    if let Some((mut beats, mut phases)) = signed_start(patterns, candidates) {
        refine_clocks(patterns, &mut beats, &mut phases, step);
        let m = pattern_match(patterns, &beats, &phases);
        fits.push((beats, phases, m));
    }
    // The best; ties (to the last bit) to the first start.
    let mut best = 0;
    for (i, f) in fits.iter().enumerate() {
        if f.2 > fits[best].2 {
            best = i;
        }
    }
    let (mut beats, mut phases, _) = fits[best].clone();
    climb_alternatives(patterns, &mut beats, &mut phases);
    let score = pattern_match(patterns, &beats, &phases);
    // Distinct: some unit's beat more than a peak's half width (4·step) or its phase at the
    // centre more than a quarter cycle away, with either global sign.
    let distinct = |b: &[f64], p: &[f64]| {
        [1.0, -1.0].iter().all(|&sg| {
            (0..units).any(|k| {
                let d = sg * p[k] + sg * b[k] * c - (phases[k] + beats[k] * c);
                (sg * b[k] - beats[k]).abs() > 4.0 * step || (d - d.round()).abs() > 0.25
            })
        })
    };
    let terms = match_terms(patterns, &beats, &phases);
    let w: Vec<f64> = patterns.iter().map(|p| p.weight).collect();
    let joint = fits
        .iter()
        .filter(|f| distinct(&f.0, &f.1))
        .map(|f| margin_z(&terms, &match_terms(patterns, &f.0, &f.1), &w))
        .fold(f64::INFINITY, f64::min);
    PatternFit {
        beats,
        phases,
        score,
        joint,
    }
}

/// The most units whose relative signs `signed_start` enumerates (`2^(U−1)` sign patterns).
pub const MAX_SIGNED_UNITS: usize = 10;

/// A start of the pattern fit from the periodogram alone. Unit `k`'s beat magnitude is its
/// strongest candidate `candidates[k][0]` and its phase that of its coefficient there
/// ([`coefficient`]: `d_k²` has its fundamental at `cos 2π(φ_k + s_k n)`, which fixes
/// `(s_k, φ_k)` up to `(−s_k, −φ_k)`); then, in rounds while the match rises (at most four):
/// of the `2^(U−1)` relative signs (each unit's `(s_k, φ_k)` kept or turned into
/// `(−s_k, −φ_k)`; unit 0's kept, the global sign is not seen) the one of the highest match
/// after two sweeps of each unit's phase over 32 values with the beats held; then each unit's
/// beat among its candidates of either sign and 32 phases, the others held, in sweeps while
/// the match rises. A unit's decision taken with the others held cannot turn two units
/// together, and the coordinate sweeps of [`fit_pattern_clocks_starts`] take each unit's
/// beat in the context of the others' starts: on the simulated hand motion both ended on
/// lower maxima than the truth's (by 3.6–17 standard errors of the match) on the draws where
/// the route missed beats. `None` for more than [`MAX_SIGNED_UNITS`] units or without a
/// candidate.
fn signed_start(
    patterns: &[WindowPattern],
    candidates: &[Vec<f64>],
) -> Option<(Vec<f64>, Vec<f64>)> {
    let u = candidates.len();
    if !(2..=MAX_SIGNED_UNITS).contains(&u)
        || candidates
            .iter()
            .any(|c| c.is_empty() || c.iter().any(|s| s.is_nan() || *s == 0.0))
    {
        return None;
    }
    let mut beats: Vec<f64> = candidates.iter().map(|c| c[0].abs()).collect();
    let mut phases: Vec<f64> = (0..u)
        .map(|k| {
            let (re, im) = coefficient(patterns, k, beats[k]);
            let a = im.atan2(re) / std::f64::consts::TAU;
            a - a.floor()
        })
        .collect();
    let phase32: Vec<f64> = (0..32).map(|j| j as f64 / 32.0).collect();
    let mut score = f64::NEG_INFINITY;
    for _round in 0..4 {
        let before = score;
        // The relative signs.
        let mut best: Option<(f64, Vec<f64>, Vec<f64>)> = None;
        for mask in 0..1usize << (u - 1) {
            let sign = |k: usize| {
                if k > 0 && (mask >> (k - 1)) & 1 == 1 {
                    -1.0
                } else {
                    1.0
                }
            };
            let b: Vec<f64> = (0..u).map(|k| sign(k) * beats[k]).collect();
            let mut p: Vec<f64> = (0..u)
                .map(|k| {
                    let x = sign(k) * phases[k];
                    x - x.floor()
                })
                .collect();
            for _ in 0..2 {
                for k in 0..u {
                    let (_, _, ph) = best_for_unit(patterns, &b, &p, k, &[b[k]], &phase32);
                    p[k] = ph;
                }
            }
            let m = pattern_match(patterns, &b, &p);
            if best.as_ref().is_none_or(|x| m > x.0) {
                best = Some((m, b, p));
            }
        }
        let (m, b, p) = best?;
        if m > score {
            (score, beats, phases) = (m, b, p);
        }
        // Each unit's beat among its candidates.
        for _ in 0..4 {
            let inner = score;
            for k in 0..u {
                let grid: Vec<f64> = candidates[k]
                    .iter()
                    .flat_map(|&c| [c.abs(), -c.abs()])
                    .collect();
                let (_, b, ph) = best_for_unit(patterns, &beats, &phases, k, &grid, &phase32);
                beats[k] = b;
                phases[k] = ph;
            }
            score = pattern_match(patterns, &beats, &phases);
            if score.partial_cmp(&inner) != Some(std::cmp::Ordering::Greater) {
                break;
            }
        }
        if score.partial_cmp(&before) != Some(std::cmp::Ordering::Greater) {
            break;
        }
    }
    Some((beats, phases))
}

/// Per window the weighted term `w·cos²` of [`pattern_match`].
fn match_terms(patterns: &[WindowPattern], beats: &[f64], phases: &[f64]) -> Vec<f64> {
    patterns
        .iter()
        .map(|p| {
            let o = others(p, beats, phases, 0);
            let x = phases[0] + beats[0] * p.center;
            p.weight * cos2(o, p, 0, x - x.floor())
        })
        .collect()
}

/// The weighted mean host sample of the patterns: phases are refined at this instant, where
/// they are nearly uncorrelated with the beats (at sample 0 a beat step of `step/8` moves
/// the phase by a large fraction of a cycle on a record far from the origin).
fn weighted_centre(patterns: &[WindowPattern]) -> f64 {
    let w: f64 = patterns.iter().map(|p| p.weight).sum();
    if w > 0.0 {
        patterns.iter().map(|p| p.weight * p.center).sum::<f64>() / w
    } else {
        0.0
    }
}

/// The maximum of `f` on `[a, b]` by golden-section search to `tol`: the abscissa and value.
/// The comparisons are the search's only decisions; where `f` is smooth and unimodal on the
/// bracket, a change of `f` at the rounding level moves the result by about the square
/// root of that change relative to the bracket, not by a grid step.
fn golden_max(f: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64, tol: f64) -> (f64, f64) {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let mut x1 = b - g * (b - a);
    let mut x2 = a + g * (b - a);
    let mut f1 = f(x1);
    let mut f2 = f(x2);
    // Stop at `tol`, or where the bracket is a few doubles wide and cannot shrink any more: a
    // `tol` below the spacing of the doubles at `a` (a beat of 0.074 cycle/sample with a
    // tolerance of 10⁻¹³ of a step of 8·10⁻⁵ is 8·10⁻¹⁸ against a spacing of 1.4·10⁻¹⁷) had
    // made this loop endless (a `calibrate-array` run on a real recording hung in it).
    while (b - a).abs() > tol.max(4.0 * f64::EPSILON * a.abs().max(b.abs())) {
        if f1 > f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = f(x2);
        }
    }
    let x = 0.5 * (a + b);
    (x, f(x))
}

/// The coordinate of a unit's match ([`UnitMatch`]) searched by [`match_max`], the other one
/// held: per window the sawtooth's argument is `x_w = ψ + s·t_w` (`t_w` the window's centre
/// from the instant the phase refers to), linear in either.
#[derive(Clone, Copy, Debug)]
enum Along {
    /// The beat `s`, the phase `ψ` held.
    Beat(f64),
    /// The phase `ψ`, the beat `s` held.
    Phase(f64),
}

impl Along {
    /// `x_w` at coordinate `x`, in the arithmetic of [`UnitMatch::sum`] (the same operations
    /// on the same operands: the same bits).
    #[inline(always)]
    fn arg(self, t: &UnitTerm, x: f64) -> f64 {
        match self {
            Along::Beat(psi) => psi + x * t.at,
            Along::Phase(beat) => x + beat * t.at,
        }
    }

    /// `dx_w/dx`.
    fn slope(self, t: &UnitTerm) -> f64 {
        match self {
            Along::Beat(_) => t.at,
            Along::Phase(_) => 1.0,
        }
    }

    /// The coordinate where `x_w` is the integer `m`.
    fn at_wrap(self, t: &UnitTerm, m: f64) -> f64 {
        match self {
            Along::Beat(psi) => (m - psi) / t.at,
            Along::Phase(beat) => m - beat * t.at,
        }
    }
}

/// How far (in cycles of a window's sawtooth argument) [`match_max`] keeps its result from a
/// wrap: far above the rounding of the argument (`|x_w| ≲ 10³`, so 1e-13) and far below any
/// resolution of the clocks (a phase step of 1e-9 cycle is 1e-12 s at 1 kHz).
const WRAP_GUARD: f64 = 1e-9;

/// The maximum of unit `k`'s match (`um`) along one coordinate on `[a, b]`, to `tol`: the
/// abscissa and the match there.
///
/// Each window's term is smooth in its sawtooth's argument except where that wraps (the unit's
/// model offset jumps by a period, and the term with it): the match is piecewise smooth, with
/// a jump wherever `x_w` crosses an integer, a few percent of the windows on the brackets of
/// [`refine_unit`] for a fast unit. A golden section over the whole bracket assumes one
/// maximum; across jumps its comparisons choose between pieces on values that a
/// rounding-sized change of the data can reorder, and it ended up to 0.13 of a beat step away
/// on one such change. Here the jumps are the pieces' ends: every wrap in the bracket is
/// located (`x_w = m`), on each piece the match is continued smoothly (each window's sawtooth
/// unwrapped by the integer it has inside the piece, so at the piece's ends it takes the
/// one-sided limits), each piece's maximum estimated from its ends and middle (the largest of
/// the three, or the parabola's vertex through them when that lies inside and is a maximum),
/// and the best piece refined by a golden section, inside which the match is smooth. The
/// pieces are shrunk by [`WRAP_GUARD`] at each end, so that the result is not on a wrap and the
/// match evaluated there later (with `frac`) is the piece's. The result is a continuous
/// function of the data except where two pieces' maxima tie, a decision between distinct
/// maxima (at a jump between two pieces of nearly equal height the two candidates are within
/// `2·WRAP_GUARD` of each other).
fn match_max(um: &UnitMatch, along: Along, a: f64, b: f64, tol: f64) -> (f64, f64) {
    // The wraps inside (a, b), with the guard in the coordinate (|dx_w/dx| ≥ 1e-300).
    let mut wraps: Vec<(f64, f64)> = Vec::new();
    for t in &um.terms {
        let s = along.slope(t);
        if s == 0.0 {
            continue;
        }
        let (ya, yb) = (along.arg(t, a), along.arg(t, b));
        let (lo, hi) = (ya.min(yb), ya.max(yb));
        let mut m = lo.floor() + 1.0;
        while m <= hi {
            let x = along.at_wrap(t, m);
            if x > a && x < b {
                wraps.push((x, WRAP_GUARD / s.abs()));
            }
            m += 1.0;
        }
    }
    wraps.sort_by(|p, q| p.0.total_cmp(&q.0));
    let mut ends = Vec::with_capacity(wraps.len() + 2);
    ends.push((a, 0.0));
    ends.extend(wraps);
    ends.push((b, 0.0));
    // Per piece: the integer each window's argument has inside it.
    let unwrapped = |lo: f64, hi: f64| -> Vec<f64> {
        let mid = 0.5 * (lo + hi);
        um.terms.iter().map(|t| along.arg(t, mid).floor()).collect()
    };
    let smooth = |x: f64, m: &[f64]| -> f64 {
        um.terms
            .iter()
            .zip(m)
            .map(|(t, m)| t.value(along.arg(t, x) - m))
            .sum()
    };
    let mut best: Option<(f64, f64, f64)> = None;
    for w in ends.windows(2) {
        let (lo, hi) = (w[0].0 + w[0].1, w[1].0 - w[1].1);
        if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
            continue;
        }
        let m = unwrapped(lo, hi);
        let mid = 0.5 * (lo + hi);
        let (fl, fm, fh) = (smooth(lo, &m), smooth(mid, &m), smooth(hi, &m));
        let mut est = fl.max(fm).max(fh);
        // The parabola through the three: vertex at mid + h(fl − fh)/(2c), value
        // fm − (fh − fl)²/(8c), with c = fl − 2fm + fh < 0 and h = (hi − lo)/2.
        let c = fl - 2.0 * fm + fh;
        if c < 0.0 && (fl - fh).abs() < -2.0 * c {
            est = est.max(fm - (fh - fl) * (fh - fl) / (8.0 * c));
        }
        if best.is_none_or(|b| est > b.0) {
            best = Some((est, lo, hi));
        }
    }
    let Some((_, lo, hi)) = best else {
        // Every piece shorter than its guards (not met: a bracket of 1e-9 cycle).
        let x = 0.5 * (a + b);
        return (x, um.sum_along(along, x));
    };
    let m = unwrapped(lo, hi);
    golden_max(&|x| smooth(x, &m), lo, hi, tol)
}

/// A unit's `(beat, phase at c)` refined continuously from `(beat, psi)` by [`match_max`], the
/// phase on `±1/128` cycle, then the beat on `±step/4`, twice; the others held (`um`, its
/// phases at `c`). Returns the refined pair and its match sum.
fn refine_unit(um: &UnitMatch, mut beat: f64, mut psi: f64, step: f64) -> (f64, f64, f64) {
    let mut score = 0.0;
    for _ in 0..2 {
        (psi, _) = match_max(
            um,
            Along::Phase(beat),
            psi - 1.0 / 128.0,
            psi + 1.0 / 128.0,
            1e-13,
        );
        (beat, score) = match_max(
            um,
            Along::Beat(psi),
            beat - step / 4.0,
            beat + step / 4.0,
            1e-13 * step,
        );
    }
    (beat, psi, score)
}

/// The grid winners of the coordinate sweeps refined continuously: sweeps of [`refine_unit`]
/// over the units until no beat moves by more than `1e-9·step` and no phase by more than
/// `1e-9` cycle (at most 30). The grid's cells are decisions a rounding-sized change of the
/// data can flip between neighbours; refined, both neighbours lead to the same maximum.
fn refine_clocks(patterns: &[WindowPattern], beats: &mut [f64], phases: &mut [f64], step: f64) {
    let c = weighted_centre(patterns);
    for _ in 0..30 {
        let mut moved: f64 = 0.0;
        for k in 0..beats.len() {
            let um = UnitMatch::new(patterns, beats, phases, k, c);
            let psi = phases[k] + beats[k] * c;
            let psi = psi - psi.floor();
            let (b, ps, _) = refine_unit(&um, beats[k], psi, step);
            let dpsi = ps - psi;
            moved = moved.max((b - beats[k]).abs() / step).max(dpsi.abs());
            beats[k] = b;
            let ph = ps - b * c;
            phases[k] = ph - ph.floor();
        }
        if moved <= 1e-9 {
            break;
        }
    }
}

/// The margin in standard errors of a weighted mean of per-window (or per-sample) terms
/// `a` over `b`: `Σ(a − b) / √(Σ (a − b − w·Δ)²)` with `Δ = Σ(a − b)/Σw` (`w` the weights the
/// terms carry: the windows as independent draws of the same mean).
fn margin_z(a: &[f64], b: &[f64], w: &[f64]) -> f64 {
    let wsum: f64 = w.iter().sum();
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let total: f64 = d.iter().sum();
    if wsum.is_nan() || wsum <= 0.0 {
        return 0.0;
    }
    let mean = total / wsum;
    let var: f64 = d
        .iter()
        .zip(w)
        .map(|(di, wi)| (di - wi * mean).powi(2))
        .sum();
    if var > 0.0 {
        total / var.sqrt()
    } else if total > 0.0 {
        f64::INFINITY
    } else {
        0.0
    }
}

/// Per unit, the margin of the fitted `(beat, phase)` over the best distinct local maximum of
/// the match with the other units held ([`Margins::beat`]): the best cell of the full grid of
/// beats (`step`) and 32 phases outside the fit's peak (a beat more than `4·step` — the
/// peak's half width of one cycle over the span — away, or a phase at the weighted centre more
/// than a quarter cycle away), refined continuously like the fit (`unit_alternative`).
pub fn pattern_margins(patterns: &[WindowPattern], beats: &[f64], phases: &[f64]) -> Vec<f64> {
    let u = beats.len();
    if patterns.len() < 2 || u < 2 {
        return vec![0.0; u];
    }
    let grids = AlternativeGrids::new(patterns);
    (0..u)
        .map(|k| unit_alternative(patterns, beats, phases, k, &grids).margin)
        .collect()
}

/// The grids of `unit_alternative`: the full grid of signed beats at `step` (a quarter cycle
/// over the patterns' span) and 32 phases, and the weighted centre `c` the phases refer to.
struct AlternativeGrids {
    step: f64,
    c: f64,
    beat: Vec<f64>,
    phase: Vec<f64>,
    weight: Vec<f64>,
}

impl AlternativeGrids {
    fn new(patterns: &[WindowPattern]) -> Self {
        let span = (patterns[patterns.len() - 1].center - patterns[0].center).max(1.0);
        let step = 0.25 / span;
        let m = (MAX_BEAT / step).ceil() as i64;
        Self {
            step,
            c: weighted_centre(patterns),
            beat: (-m..=m).map(|i| i as f64 * step).collect(),
            phase: (0..32).map(|j| j as f64 / 32.0).collect(),
            weight: patterns.iter().map(|p| p.weight).collect(),
        }
    }
}

/// Unit `k`'s best distinct local maximum of the match, the other units held.
struct Alternative {
    /// Its beat and its phase at host sample 0.
    beat: f64,
    phase: f64,
    /// The match sum there minus the match sum at the fitted `(beat, phase)`.
    gain: f64,
    /// The fitted over the alternative, in standard errors ([`margin_z`]; negative when the
    /// alternative matches better).
    margin: f64,
}

/// The most units' moves `climb_alternatives` makes.
pub const MAX_CLIMB: usize = 16;

/// Moves the fit to a higher maximum of the match while some unit has one with the others
/// held: per round every unit's best distinct local maximum (`unit_alternative`), the one of
/// the largest gain taken when it raises the match sum, then every unit refined again
/// ([`refine_clocks`]); at most [`MAX_CLIMB`] rounds. Returns the moves made.
fn climb_alternatives(patterns: &[WindowPattern], beats: &mut [f64], phases: &mut [f64]) -> usize {
    let u = beats.len();
    if patterns.len() < 2 || u < 2 {
        return 0;
    }
    let g = AlternativeGrids::new(patterns);
    let mut moves = 0;
    for _ in 0..MAX_CLIMB {
        let before = pattern_match(patterns, beats, phases);
        let (k, alt) = (0..u)
            .map(|k| (k, unit_alternative(patterns, beats, phases, k, &g)))
            .max_by(|a, b| a.1.gain.total_cmp(&b.1.gain))
            .expect("at least two units");
        if alt.gain.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            break;
        }
        let (old_b, old_p) = (beats[k], phases[k]);
        beats[k] = alt.beat;
        phases[k] = alt.phase;
        refine_clocks(patterns, beats, phases, g.step);
        if pattern_match(patterns, beats, phases) <= before {
            // Not an improvement after all (the refinement of the others moved back): stop
            // where the match was highest.
            beats[k] = old_b;
            phases[k] = old_p;
            refine_clocks(patterns, beats, phases, g.step);
            break;
        }
        moves += 1;
    }
    moves
}

/// Unit `k`'s best distinct local maximum (module doc of [`pattern_margins`]), with its margin.
fn unit_alternative(
    patterns: &[WindowPattern],
    beats: &[f64],
    phases: &[f64],
    k: usize,
    g: &AlternativeGrids,
) -> Alternative {
    let (step, c) = (g.step, g.c);
    let um = UnitMatch::new(patterns, beats, phases, k, c);
    let psi0 = phases[k] + beats[k] * c;
    let best: Vec<f64> = um.terms(beats[k], psi0).collect();
    let mut alt = (f64::NEG_INFINITY, 0.0, 0.0);
    um.scan(&g.beat, &g.phase, |s, psi, sc| {
        let dpsi = psi - psi0 - (psi - psi0).round();
        if (s - beats[k]).abs() <= 4.0 * step && dpsi.abs() <= 0.25 {
            return;
        }
        if sc > alt.0 {
            alt = (sc, s, psi);
        }
    });
    if alt.0 == f64::NEG_INFINITY {
        return Alternative {
            beat: beats[k],
            phase: phases[k],
            gain: f64::NEG_INFINITY,
            margin: f64::INFINITY,
        };
    }
    let (s, psi, _) = refine_unit(&um, alt.1, alt.2, step);
    let other: Vec<f64> = um.terms(s, psi).collect();
    let ph = psi - s * c;
    Alternative {
        beat: s,
        phase: ph - ph.floor(),
        gain: other.iter().sum::<f64>() - best.iter().sum::<f64>(),
        margin: margin_z(&best, &other, &g.weight),
    }
}

/// The best `(score, beat, phase)` of unit `k` over a grid of beats and phases, the other
/// units held at `beats`, `phases`.
pub(crate) type UnitSearch<'a> =
    dyn Fn(&[f64], &[f64], usize, &[f64], &[f64]) -> (f64, f64, f64) + 'a;

/// Coordinate sweeps over the units (at most four): each unit on the full grid of signed beats
/// in `±`[`MAX_BEAT`] at `step` and 32 phases, then on a grid eight times finer around the
/// best, by `best`; stops when a sweep raises the score by less than `tol` (relative). Returns
/// the last score.
pub(crate) fn coordinate_sweeps(
    beats: &mut [f64],
    phases: &mut [f64],
    step: f64,
    tol: f64,
    best: &UnitSearch<'_>,
) -> f64 {
    let m = (MAX_BEAT / step).ceil() as i64;
    let coarse: Vec<f64> = (-m..=m).map(|i| i as f64 * step).collect();
    let phase32: Vec<f64> = (0..32).map(|i| i as f64 / 32.0).collect();
    let mut score = f64::NEG_INFINITY;
    for _sweep in 0..4 {
        let before = score;
        for k in 0..beats.len() {
            let (_, s, ph) = best(beats, phases, k, &coarse, &phase32);
            let fine_b: Vec<f64> = (-8..=8).map(|i| s + i as f64 * step / 8.0).collect();
            let fine_p: Vec<f64> = (-8..=8).map(|i| ph + i as f64 / 256.0).collect();
            let (sc, s, ph) = best(beats, phases, k, &fine_b, &fine_p);
            beats[k] = s;
            phases[k] = ph - ph.floor();
            score = sc;
        }
        if score <= before * (1.0 + tol) {
            break;
        }
    }
    score
}

/// Tracks the phases of clocks with fixed signed `beats` on the window patterns: at block
/// centres every [`BLOCK`]/2 host samples, each unit's phase by [`pattern_match`] on the windows
/// within [`BLOCK`] samples (coordinate sweeps on a local grid of ±1/8 cycle around the
/// previous block's), unwrapped. Blocks whose windows explain less than a tenth of the mean are
/// bridged by interpolation; without any, `start` is held.
pub fn track_phases_fit(patterns: &[WindowPattern], beats: &[f64], start: &[f64]) -> PhaseTrack {
    track_phases_fit_with(patterns, beats, start, BLOCK)
}

/// [`track_phases_fit`] with blocks of `block` host samples (centres every `block`/2).
pub fn track_phases_fit_with(
    patterns: &[WindowPattern],
    beats: &[f64],
    start: &[f64],
    block: usize,
) -> PhaseTrack {
    let block = block.max(2 * WINDOW);
    let u = beats.len();
    let held = || PhaseTrack {
        at: vec![0.0],
        phase: start.iter().map(|p| vec![*p]).collect(),
    };
    if patterns.is_empty() {
        return held();
    }
    let first = patterns[0].center;
    let last = patterns[patterns.len() - 1].center;
    let total: f64 = patterns.iter().map(|p| p.weight).sum();
    let per_sample = total / (last - first + WINDOW as f64);
    let half = block as f64 / 2.0;
    let mut at = Vec::new();
    let mut phase = vec![Vec::new(); u];
    let mut cur = start.to_vec();
    let local: Vec<f64> = (-16..=16).map(|i| i as f64 / 128.0).collect();
    let mut c = first + half;
    while c < last + half {
        let lo = patterns.partition_point(|p| p.center < c - half);
        let hi = patterns.partition_point(|p| p.center < c + half);
        let w: f64 = patterns[lo..hi].iter().map(|p| p.weight).sum();
        if hi > lo && w >= 0.1 * per_sample * block as f64 {
            let block = &patterns[lo..hi];
            for sweep in 0..if at.is_empty() { 4 } else { 2 } {
                for k in 0..u {
                    // The first block searches every phase (the start may be another record's).
                    let grid: Vec<f64> = if at.is_empty() && sweep < 2 {
                        (0..64).map(|i| i as f64 / 64.0).collect()
                    } else {
                        local.iter().map(|d| cur[k] + d).collect()
                    };
                    let (_, _, ph) = best_for_unit(block, beats, &cur, k, &[beats[k]], &grid);
                    cur[k] = ph;
                }
            }
            // The grid's winners refined continuously ([`match_max`] on ±1/256 cycle, sweeps
            // until no phase moves by 1e-9 cycle): a cell of the grid is a decision a
            // rounding-sized change of the data can flip to its neighbour.
            for _ in 0..30 {
                let mut moved: f64 = 0.0;
                for k in 0..u {
                    let um = UnitMatch::new(block, beats, &cur, k, 0.0);
                    let (ph, _) = match_max(
                        &um,
                        Along::Phase(beats[k]),
                        cur[k] - 1.0 / 256.0,
                        cur[k] + 1.0 / 256.0,
                        1e-13,
                    );
                    moved = moved.max((ph - cur[k]).abs());
                    cur[k] = ph;
                }
                if moved <= 1e-9 {
                    break;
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
        return held();
    }
    PhaseTrack { at, phase }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The golden section ends where its bracket can shrink no more: a tolerance below the
    /// spacing of the doubles at the bracket (here 10⁻²⁰ at 0.074 and at −0.074, where the
    /// spacing is 1.4·10⁻¹⁷; and 0) had made the loop endless. It must stop within the
    /// ~80 evaluations that take a bracket of 0.01 down to a few doubles, at the maximum.
    #[test]
    fn the_golden_section_stops_below_the_spacing_of_the_doubles() {
        for (x0, tol) in [
            (0.0738, 1e-20),
            (-0.0738, 1e-20),
            (0.0738, 0.0),
            (1e-3, 1e-20),
        ] {
            let calls = std::cell::Cell::new(0usize);
            let f = |x: f64| {
                calls.set(calls.get() + 1);
                -(x - x0) * (x - x0)
            };
            let (x, _) = golden_max(&f, x0 - 0.004, x0 + 0.006, tol);
            assert!(calls.get() < 120, "{} evaluations", calls.get());
            // A quadratic's maximum by comparisons: to the square root of the rounding of
            // its values relative to the bracket, about 1e-8 · 0.01.
            assert!((x - x0).abs() < 1e-9, "x {x} against {x0}");
        }
    }

    /// Five clocks `(beat, phase)` like the MIMU4444BT's (beats 0.0006–0.04 cycles a sample,
    /// two of them fast, two negative).
    const FIVE_CLOCKS: [(f64, f64); 5] = [
        (0.0405, 0.15),
        (-0.0360, 0.62),
        (0.0053, 0.33),
        (0.0133, 0.81),
        (-0.0006, 0.47),
    ];

    /// Clock models of period 1 ms with the beats and phases of `truth`.
    fn clock_models(truth: &[(f64, f64)]) -> Vec<ClockModel> {
        truth
            .iter()
            .map(|&(beat, phase)| ClockModel {
                period: 1e-3,
                beat,
                phase,
            })
            .collect()
    }

    /// Patterns of clocks `(beat, phase)` every 4 host samples: the normalised model offsets
    /// with Gaussian noise of `noise` per entry, re-normalised.
    fn patterns(
        clocks: &[ClockModel],
        windows: usize,
        noise: f64,
        seed: u64,
    ) -> Vec<WindowPattern> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..windows)
            .filter_map(|w| {
                let n = (w * WINDOW) as f64;
                let mut d = offsets_at(clocks, |u, _| clocks[u].phase, n);
                if !center_normalise(&mut d) {
                    return None;
                }
                for v in &mut d {
                    *v += noise * rng.sample::<f64, _>(rand_distr::StandardNormal);
                }
                center_normalise(&mut d).then(|| WindowPattern::new(n, d, 1.0, None))
            })
            .collect()
    }

    #[test]
    fn the_pattern_match_is_the_mean_squared_cosine() {
        // Independent route: δ̂ from offsets_at, the cosine by dot products.
        let clocks: Vec<ClockModel> = [(0.013, 0.1), (-0.036, 0.7), (0.004, 0.35)]
            .iter()
            .map(|&(beat, phase)| ClockModel {
                period: 1e-3,
                beat,
                phase,
            })
            .collect();
        let pats = patterns(&clocks, 300, 0.3, 1);
        let trial = [0.012, -0.030, 0.005];
        let ph = [0.2, 0.6, 0.3];
        let tc: Vec<ClockModel> = (0..3)
            .map(|k| ClockModel {
                period: 1e-3,
                beat: trial[k],
                phase: ph[k],
            })
            .collect();
        let mut direct = 0.0;
        for p in &pats {
            let d = offsets_at(&tc, |u, _| tc[u].phase, p.center);
            let dot: f64 = d.iter().zip(&p.pattern).map(|(a, b)| a * b).sum();
            let nn: f64 = d.iter().map(|a| a * a).sum();
            direct += dot * dot / nn;
        }
        direct /= pats.len() as f64;
        let fast = pattern_match(&pats, &trial, &ph);
        // Both are sums of the same 300 terms in [0, 1]: agreement to rounding.
        assert!((fast - direct).abs() < 1e-12, "{fast} {direct}");
        // The truth matches better than the trial.
        let b: Vec<f64> = clocks.iter().map(|c| c.beat).collect();
        let p: Vec<f64> = clocks.iter().map(|c| c.phase).collect();
        assert!(pattern_match(&pats, &b, &p) > fast + 0.1);
    }

    #[test]
    fn the_pattern_fit_recovers_signed_beats_from_wrong_starts() {
        // Five clocks like the MIMU4444BT's (beats 0.0006–0.04 cycles per sample), noisy
        // patterns (noise 0.3 per entry of a unit vector of 5: |cos| with the truth ≈ 0.83),
        // two of the five starting beats wrong.
        let truth = FIVE_CLOCKS;
        let clocks = clock_models(&truth);
        let pats = patterns(&clocks, 800, 0.3, 7);
        let start = [0.008, 0.0034, 0.0053, 0.0133, 0.0006];
        let (beats, _, m) = fit_pattern_clocks(&pats, &start);
        // Only the relative signs are seen: align the global sign on the first unit.
        let sign = if beats[0] * truth[0].0 < 0.0 {
            -1.0
        } else {
            1.0
        };
        let span = pats[pats.len() - 1].center - pats[0].center;
        for (k, b) in beats.iter().enumerate() {
            // Within the fit's resolution, a quarter cycle over the span.
            assert!(
                (sign * b - truth[k].0).abs() < 0.25 / span,
                "unit {k}: {b} vs {} ({beats:?})",
                truth[k].0
            );
        }
        // The fit's match is at least the truth's: the grid winners are refined continuously to
        // the maximum of the truth's peak, which noisy patterns put slightly off the truth
        // (measured 0.77175 against 0.77142; the grids alone stopped at 0.761). The 1e-4 allows
        // for the match's small jumps (each window's term jumps where a unit's sawtooth wraps).
        let b: Vec<f64> = clocks.iter().map(|c| c.beat).collect();
        let p: Vec<f64> = clocks.iter().map(|c| c.phase).collect();
        let at_truth = pattern_match(&pats, &b, &p);
        assert!(m >= at_truth - 1e-4, "{m} {at_truth}");
    }

    /// The continuous refinement of the grid winners ([`refine_clocks`]) on matches with wraps:
    /// 20 draws each of noisy patterns (0.3 and 1.0 per entry of a unit vector of 5; at 1.0
    /// the patterns are noise-dominated, as the real array's are) of five clocks with two fast
    /// units (beats 0.04 cycle a sample: their sawtooths wrap in several percent of the windows
    /// across the brackets), refined from the same grid winners before and after every pattern
    /// entry is perturbed by up to 1e-14 relative (two draws of the perturbation). No beat may
    /// move by 1e-5 of a grid step, no phase by 1e-5 cycle. A rounding-sized change of the
    /// match moves a golden section's end at a smooth maximum by about `√(ε f/f″)` (the match
    /// falls by a fraction of itself over the peak's half width of four steps: about 1e-7
    /// step), and the coordinate sweeps pass such moves on between the units; measured: up to
    /// 7.4e-7 step and 1.1e-7 cycle, at 1e-12 as at 1e-14. A decision between the match's jumps
    /// fails it by orders of magnitude: with golden sections over the whole brackets (before
    /// [`match_max`]) 35 of the 80 perturbed runs moved, by up to 0.12 step and 2.3e-2 cycle
    /// at 1e-14 (0.14 step, 2.4e-2 cycle at 1e-12: the size of the perturbation did not matter).
    #[test]
    fn the_refinement_moves_by_rounding_on_rounding_sized_changes() {
        let truth = FIVE_CLOCKS;
        let clocks = clock_models(&truth);
        let (mut worst_beat, mut worst_phase): (f64, f64) = (0.0, 0.0);
        for (noise, first) in [(0.3, 100), (1.0, 200)] {
            for seed in first..first + 20 {
                let pats = patterns(&clocks, 300, noise, seed);
                let span = pats[pats.len() - 1].center - pats[0].center;
                let step = 0.25 / span;
                let mut beats: Vec<f64> = truth.iter().map(|t| t.0).collect();
                let mut phases: Vec<f64> = truth.iter().map(|t| t.1).collect();
                coordinate_sweeps(&mut beats, &mut phases, step, 1e-6, &|b, p, k, bg, pg| {
                    best_for_unit(&pats, b, p, k, bg, pg)
                });
                let (mut b1, mut p1) = (beats.clone(), phases.clone());
                refine_clocks(&pats, &mut b1, &mut p1, step);
                let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
                for _ in 0..2 {
                    let moved: Vec<WindowPattern> = pats
                        .iter()
                        .map(|p| {
                            let d: Vec<f64> = p
                                .pattern
                                .iter()
                                .map(|v| v * (1.0 + 1e-14 * rng.random_range(-1.0..1.0)))
                                .collect();
                            WindowPattern::new(p.center, d, p.weight, None)
                        })
                        .collect();
                    let (mut b2, mut p2) = (beats.clone(), phases.clone());
                    refine_clocks(&moved, &mut b2, &mut p2, step);
                    for k in 0..truth.len() {
                        worst_beat = worst_beat.max((b2[k] - b1[k]).abs() / step);
                        let d = p2[k] - p1[k];
                        worst_phase = worst_phase.max((d - d.round()).abs());
                    }
                }
            }
        }
        assert!(
            worst_beat < 1e-5 && worst_phase < 1e-5,
            "beat moved by {worst_beat:e} step, phase by {worst_phase:e} cycle"
        );
    }

    /// The window patterns are continuous in the data: on draw 4 of the rounding test's array
    /// every input perturbed by up to 1e-12 and by the same draws scaled to 1e-14 relative,
    /// the largest move of a pattern entry must shrink with the perturbation. To first order
    /// it shrinks by the ratio of the sizes, 1e-2 (measured: 7.3e-9 and 7.2e-11, the median
    /// window 2.0e-10 and 1.9e-12); the bound 0.1 leaves the second order and the rounding of
    /// the computation itself (at 1e-15 the move is still 7.7e-12, in proportion) a factor
    /// ten. A jump fails it: when the per-window least squares were solved by nalgebra's SVD,
    /// the worst window moved by 3.4e-2 at 1e-12, 1e-13, 1e-14 and 1e-15 alike (an inaccurate
    /// decomposition on one of the perturbed inputs: module `lsq`).
    #[test]
    fn window_patterns_move_in_proportion_to_the_perturbation() {
        let c = crate::clocks::tests::clocked_record(4, 1500);
        let base = window_patterns(&c.model, &c.p, &c.omega, &c.index);
        let worst = |size: f64| -> f64 {
            let (p, o, _) = c.perturbed_by(4, size);
            let moved = window_patterns(&c.model, &p, &o, &c.index);
            assert_eq!(
                moved.len(),
                base.len(),
                "the windows kept changed at {size:e}"
            );
            base.iter()
                .zip(&moved)
                .flat_map(|(a, b)| a.pattern.iter().zip(&b.pattern).map(|(x, y)| (x - y).abs()))
                .fold(0.0, f64::max)
        };
        let (large, small) = (worst(1e-12), worst(1e-14));
        assert!(large > 0.0, "the perturbation did not reach the patterns");
        assert!(
            small <= 0.1 * large,
            "moves {large:e} at 1e-12, {small:e} at 1e-14"
        );
    }

    /// The rounding test of the window-pattern route (module doc, "Stability") on the fixed
    /// draws 1 ..= 4 of the simulated MIMU4444BT-like array of `clocks`' test (none left
    /// out): every input value perturbed by up to 1e-12 relative and the clocks estimated
    /// again. On these draws the route mostly does not find the true beats (the patterns are
    /// noise-dominated at this noise level: `clocks`' doc), which is what makes them a test of
    /// the decisions:
    /// - where the two runs end on distinct maxima (a different joint solution), the fit must
    ///   have reported the joint decision as ambiguous in at least one run (its margin is
    ///   continuous too, so a decision that flips sits near zero in both);
    /// - otherwise every unit whose beat decision both runs report as separated must keep
    ///   its beat to 1e-5 of the resolution and its phase to 1e-5 cycle. Measured with the
    ///   refinement by pieces ([`match_max`]), perturbation draws 1–4 (the test's) and 14 at
    ///   1e-12, 5 and 6 at 1e-14: beats by up to 4.0e-7 of the resolution, phases by up to
    ///   2.2e-8 cycle, on every unit of every draw, at 1e-14 as at 1e-12 (the floor of the
    ///   golden sections' `√ε` ends at smooth maxima, passed between the units by the sweeps),
    ///   and every draw ends on the same maximum in both runs, with the same margins to 1e-7.
    ///   Before, with golden sections across the match's jumps, the moves did not shrink
    ///   with the perturbation: on draw 4 beats by up to 6e-3 of the resolution and phases by
    ///   1.8e-4 cycle at 1e-12 and 1e-14 alike, draw 3 ended on another maximum (reported:
    ///   joint margins 1.77 and 0.68), and on the input before commit 2fba492 perturbation
    ///   draw 6 at 1e-14 moved unit 6 by 0.13 resolution and 2.9e-3 cycle (the bounds were
    ///   then 2 % of the resolution and 1e-3 cycle, which that draw broke). Before the window
    ///   patterns were solved by QR, the patterns themselves jumped (nalgebra's SVD, module
    ///   doc) and moved draw 4's unit 0 by 2.0e-3 cycle at 1e-12, 1e-13 and 1e-14 alike;
    /// - the sign must be kept where both runs report it separated.
    ///
    /// Before the grid winners were refined continuously and the starts compared, the draws
    /// 3, 5 and 7 of 1–8 changed beats by 13–356 resolutions without any report; now the
    /// joint margins of draws 1–4 are 0.30, 0.37, 1.09 and 2.99 (the same in both runs).
    #[test]
    fn pattern_clocks_do_not_flip_on_rounding_or_report_the_ambiguity() {
        let mut checked = 0;
        let mut reported = 0;
        for seed in 1..=4 {
            let (c, r) = pattern_rounding(seed);
            checked += c;
            reported += r;
        }
        // Not vacuous on these draws: units were compared, and ambiguity was reported.
        assert!(checked > 0 && reported > 0, "{checked} {reported}");
    }

    fn pattern_rounding(seed: u64) -> (usize, usize) {
        let c = crate::clocks::tests::clocked_record(seed, 1500);
        let fit = estimate_clocks(
            &c.model,
            &c.p,
            &c.omega,
            &c.ang_accel,
            &c.index,
            1e-3,
            false,
        )
        .unwrap();
        let (p2, o2, a2) = c.perturbed(seed);
        let fit2 = estimate_clocks(&c.model, &p2, &o2, &a2, &c.index, 1e-3, false).unwrap();
        let (m1, m2) = (fit.margin.clone().unwrap(), fit2.margin.clone().unwrap());
        let res = 0.25 / c.index[c.index.len() - 1];
        let units = fit.clocks.len();
        // The global sign of the fit is a decision of its own: compare with it aligned.
        let sg = if fit
            .clocks
            .iter()
            .zip(&fit2.clocks)
            .map(|(a, b)| a.beat * b.beat)
            .sum::<f64>()
            < 0.0
        {
            -1.0
        } else {
            1.0
        };
        let moved: Vec<(f64, f64)> = fit
            .clocks
            .iter()
            .zip(&fit2.clocks)
            .map(|(a, b)| {
                let dp = a.phase - sg * b.phase;
                ((a.beat - sg * b.beat).abs() / res, (dp - dp.round()).abs())
            })
            .collect();
        let distinct = moved.iter().any(|&(db, dp)| db > 4.0 || dp > 0.25);
        let mut reported = 0;
        if m1.joint < AMBIGUOUS || m2.joint < AMBIGUOUS {
            reported += 1;
        }
        if distinct {
            assert!(
                m1.joint < AMBIGUOUS || m2.joint < AMBIGUOUS,
                "seed {seed}: another maximum ({moved:?}) without a report ({m1:?} / {m2:?})"
            );
            return (0, reported);
        }
        if sg < 0.0 {
            assert!(
                m1.ambiguous_sign() || m2.ambiguous_sign(),
                "seed {seed}: the sign flipped without a report ({m1:?} / {m2:?})"
            );
        }
        let mut checked = 0;
        for (k, &(db, dp)) in moved.iter().enumerate().take(units) {
            if m1.beat[k] >= AMBIGUOUS && m2.beat[k] >= AMBIGUOUS {
                checked += 1;
                assert!(
                    db < 1e-5 && dp < 1e-5,
                    "seed {seed}, unit {k}: beat moved by {db:.2e} resolutions, phase by \
                     {dp:.2e} cycle ({m1:?} / {m2:?})"
                );
            }
        }
        (checked, reported)
    }

    /// The scoring samples of [`estimate_clocks`] on a clocked record, with its true beats and
    /// a constant phase track of its true phases.
    fn true_scoring(
        c: &crate::clocks::tests::Clocked,
        ang_accel: &[Vec3],
        omega: &[Vec3],
    ) -> (Vec<usize>, Vec<f64>, PhaseTrack) {
        let truth = c.truth.clocks.as_ref().unwrap();
        let mut order: Vec<usize> = (0..c.p.len()).collect();
        let excitation: Vec<f64> = (0..c.p.len())
            .map(|i| ang_accel[i].norm() + omega[i].norm_squared())
            .collect();
        order.sort_by(|&a, &b| excitation[b].total_cmp(&excitation[a]));
        let mut pick: Vec<usize> = order.into_iter().take(SCORE_SAMPLES).collect();
        pick.sort_unstable();
        let beats = truth.iter().map(|k| k.beat).collect();
        let track = PhaseTrack {
            at: vec![0.0],
            phase: truth.iter().map(|k| vec![k.phase]).collect(),
        };
        (pick, beats, track)
    }

    /// The direct cost (`fixed_cost`, the offsets of each sign and period from `offsets_at`,
    /// the projector from each one's own `H`) at sign `±` and period `period`.
    #[allow(clippy::too_many_arguments)]
    fn direct_cost(
        c: &crate::clocks::tests::Clocked,
        pick: &[usize],
        beats: &[f64],
        track: &PhaseTrack,
        sign: f64,
        period: f64,
    ) -> f64 {
        let mut track = track.clone();
        track
            .phase
            .iter_mut()
            .for_each(|ph| ph.iter_mut().for_each(|v| *v *= sign));
        let clocks: Vec<ClockModel> = beats
            .iter()
            .map(|&beat| ClockModel {
                period,
                beat: sign * beat,
                phase: 0.0,
            })
            .collect();
        fixed_cost(
            &c.model,
            &c.p,
            &c.omega,
            &c.ang_accel,
            &c.index,
            pick,
            &clocks,
            &track,
            true,
        )
    }

    /// Independent route for the period and sign of [`estimate_clocks`] ([`SecondOrder`]): on
    /// the fixed draws 1 ..= 4 of `clocks`' simulated array, with the true beats and phases,
    /// the direct cost at both signs and scales `t` of 0.3, 1 and 2.5 must equal the quadratic
    /// `‖r_i − t v_i‖²` (the two differ by their projectors' rounding, each from its own
    /// `H`: relative 1e-10 leaves a factor 1e4 over the rounding of sums of 800 projections
    /// of 24 entries; measured 1.3e-14), and the chosen period must be the vertex of the
    /// parabola through the direct cost at `0.9 T`, `T`, `1.1 T` to 1e-9 relative (rounding
    /// of that three-point vertex, `ε·cost/(cost″·(0.1T)²)` relative, at most 1e-12 here;
    /// measured 4.7e-15). Nominal periods 0.6 to 1.6 ms must give the same period to 1e-12
    /// relative (measured 4.4e-15). The golden section of before failed both: its ends lie on
    /// a lattice fixed by its comparisons, off the vertex by up to 8.1e-7 relative and moving
    /// with the nominal period by as much. (On these draws the minimum lies at 0.83–0.89 ms
    /// against the simulation's 1 ms, with the true clocks: a bias of the route, whose `Ω`
    /// and `Ω̇` are held at the no-timing solution; not investigated further, as the period
    /// is held at its nominal value by default.)
    #[test]
    fn the_period_is_the_minimum_of_the_direct_cost() {
        let (mut worst_quad, mut worst_vertex, mut worst_nominal): (f64, f64, f64) =
            (0.0, 0.0, 0.0);
        for seed in 1..=4 {
            let c = crate::clocks::tests::clocked_record(seed, 1500);
            let (pick, beats, track) = true_scoring(&c, &c.ang_accel, &c.omega);
            let so = |nominal: f64| {
                SecondOrder::new(
                    &c.model,
                    &c.p,
                    &c.omega,
                    &c.ang_accel,
                    &pick,
                    &beats,
                    &track,
                    &c.index,
                    nominal,
                )
                .unwrap()
            };
            let s1 = so(1e-3);
            for sign in [1.0, -1.0] {
                for scale in [0.3, 1.0, 2.5] {
                    let direct = direct_cost(&c, &pick, &beats, &track, sign, scale * 1e-3);
                    let quad = s1.mean(sign * scale);
                    worst_quad = worst_quad.max((quad - direct).abs() / direct);
                }
            }
            let choice = s1.choose(1e-3, true);
            let (sign, t) = (choice.sign, choice.period);
            let f = |x: f64| direct_cost(&c, &pick, &beats, &track, sign, x);
            let h = 0.1 * t;
            let (fm, f0, fp) = (f(t - h), f(t), f(t + h));
            let vertex = t - 0.5 * h * (fp - fm) / (fp - 2.0 * f0 + fm);
            worst_vertex = worst_vertex.max((vertex - t).abs() / t);
            for nominal in [0.6e-3, 0.8e-3, 1.25e-3, 1.6e-3] {
                let other = so(nominal).choose(nominal, true);
                assert_eq!(
                    other.sign, sign,
                    "seed {seed}: the sign changed at {nominal:e}"
                );
                worst_nominal = worst_nominal.max((other.period - t).abs() / t);
            }
        }
        eprintln!(
            "quadratic vs direct {worst_quad:e}, period vs vertex {worst_vertex:e}, over the \
             nominal periods {worst_nominal:e}"
        );
        assert!(
            worst_quad < 1e-10 && worst_vertex < 1e-9 && worst_nominal < 1e-12,
            "quadratic vs direct {worst_quad:e}, period vs vertex {worst_vertex:e}, over the \
             nominal periods {worst_nominal:e}"
        );
    }

    /// The property test of the period's continuity: on the fixed draws 1 ..= 4 of `clocks`'
    /// simulated array with the true beats and phases, nominal periods 0.6 to 1.6 ms, every
    /// input perturbed three times by up to 1e-12 relative and by the same draws scaled to
    /// 1e-14, the largest relative move of the chosen period must shrink with the
    /// perturbation (to first order by the ratio of the sizes, 1e-2; measured 1.8e-11 and
    /// 1.9e-13; bound 0.1 as in `window_patterns_move_in_proportion_to_the_perturbation`) and
    /// stay below 1e-11 at 1e-14 (measured 1.9e-13: the period amplifies the input's change
    /// about twenty times). The sign must not change. Measured on the golden section of
    /// before, on the same 120 perturbed runs: no move at all (its end is a step function
    /// of the data, with steps of about 1e-6 of the period that a rounding-sized change
    /// crosses with a probability of about 1e-6), so the golden section did not jump on
    /// rounding either; it stood off the minimum instead (previous test).
    #[test]
    fn the_period_moves_in_proportion_to_the_perturbation() {
        let (mut large, mut small): (f64, f64) = (0.0, 0.0);
        for seed in 1..=4 {
            let c = crate::clocks::tests::clocked_record(seed, 1500);
            let (pick, beats, track) = true_scoring(&c, &c.ang_accel, &c.omega);
            for nominal in [0.6e-3, 0.8e-3, 1e-3, 1.25e-3, 1.6e-3] {
                let choose = |p: &[Vec<f64>], o: &[Vec3], a: &[Vec3]| {
                    SecondOrder::new(&c.model, p, o, a, &pick, &beats, &track, &c.index, nominal)
                        .unwrap()
                        .choose(nominal, true)
                };
                let base = choose(&c.p, &c.omega, &c.ang_accel);
                for draw in 0..3u64 {
                    for (size, worst) in [(1e-12, &mut large), (1e-14, &mut small)] {
                        let (p2, o2, a2) = c.perturbed_by(seed * 100 + draw, size);
                        let m = choose(&p2, &o2, &a2);
                        assert_eq!(m.sign, base.sign, "seed {seed}: the sign flipped");
                        *worst = worst.max((m.period - base.period).abs() / base.period);
                    }
                }
            }
        }
        eprintln!("moves {large:e} at 1e-12, {small:e} at 1e-14");
        assert!(large > 0.0, "the perturbation did not reach the period");
        assert!(
            small <= 0.1 * large && small < 1e-11,
            "moves {large:e} at 1e-12, {small:e} at 1e-14"
        );
    }
}
