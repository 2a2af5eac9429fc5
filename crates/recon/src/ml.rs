//! The `ml` solver: maximum likelihood for `N ≥ 9` by variable projection.
//!
//! # The estimate
//!
//! With calibrated outputs `p_j = (y_j − b_j)/k_j` and independent Gaussian noise of standard
//! deviation `σ_j/|k_j|` on `p_j`, the negative log-likelihood of one sample is, up to a
//! constant, `‖W^{1/2}(p − H[σ_L; Ω̇] − q(Ω))‖²` with `W = diag(k_j²/σ_j²)`, `H_j = [s_jᵀ c_jᵀ]`
//! and `q_j(Ω) = Ωᵀ M_j Ω` (docs/notes.md §4). For fixed `Ω` the minimum over `(σ_L, Ω̇)` is linear least
//! squares, so the problem reduces to three unknowns (a *variable projection*):
//!
//! ```text
//! min_Ω ‖(I − H_w H_w⁺) W^{1/2} (p − q(Ω))‖² = min_Ω Σ_ℓ (P_ℓ − Ωᵀ A_ℓ Ω)²,
//! H_w = W^{1/2} H = U S Vᵀ,  K = U[:, 6..N],  B = Kᵀ W^{1/2},  P = B p,  A_ℓ = Σ_j B_ℓj M_j.
//! ```
//!
//! `H` does not depend on `Ω`, so the projected residual `r_ℓ = P_ℓ − ΩᵀA_ℓΩ` has the exact
//! Jacobian `∂r_ℓ/∂Ω = −2 (A_ℓΩ)ᵀ`, the cost `‖r‖²` the gradient `−4 Σ_ℓ r_ℓ A_ℓ Ω` and the
//! Hessian `2(J_rᵀJ_r − 2 Σ_ℓ r_ℓ A_ℓ)`. [`refine`] minimises it by Levenberg–Marquardt
//! (Marquardt's diagonal scaling `diag(J_rᵀJ_r)`) on the *exact* Hessian rather than its
//! Gauss–Newton part: the residual term is a free 3×3 sum, and without it the iteration
//! converges only linearly on noisy samples near a poorly resolved direction of `Ω` (a Gauss–
//! Newton version needed more than 50 iterations on such samples in the property test). It
//! then back-substitutes `[σ_L; Ω̇] = H_w⁺ W^{1/2} (p − q(Ω))`. Without noise levels every weight
//! is 1 and the cost is in (m/s²)²; with them it is a χ² with `N − 9` degrees of freedom.
//!
//! The cost is even in `Ω`: `refine` converges to the branch whose basin holds its start.
//! [`MlSolver`] supplies the start from history: `Ω_prev + Ω̇_prev·dt`, the first sample from
//! `Options::initial_rate`. **Decision**: without an initial rate, a layout of `N ≥ 12` starts
//! from the [`crate::linear`] estimate (its sign convention: the largest component of `Ω`
//! positive), and a smaller layout is refused, since there the branch cannot be chosen without
//! the global solvers of `auto`.
//!
//! # Example
//! ```
//! use kinematics::{Motion, Vec3};
//! use recon::ml::{Projection, RefineOptions, refine};
//!
//! let layout = simgen::random_layout(10, 0.3, 3);
//! let truth = Motion::new(Vec3::new(1.0, 0.0, -9.8), Vec3::new(2.0, -1.0, 0.5),
//!                         Vec3::new(3.0, 1.0, -2.0));
//! let y = layout.outputs(&truth);
//! let proj = Projection::new(&layout, None).unwrap();
//! // Start 10 % off the truth; exact data converge to it.
//! let r = refine(&proj, &y, truth.ang_rate * 1.1, &RefineOptions::default()).unwrap();
//! assert!((r.motion.ang_rate - truth.ang_rate).norm() < 1e-9);
//! assert!((r.motion.ang_accel - truth.ang_accel).norm() < 1e-8);
//! ```

use kinematics::{Layout, Motion, Vec3};

use crate::error::ReconError;
use crate::linear::LinearSolver;
pub use crate::projection::{Projection, Reduced};
use crate::solver::{Estimate, Options, Solver};

/// Stopping rules of [`refine`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineOptions {
    /// Most Levenberg–Marquardt iterations (accepted or rejected).
    pub max_iters: usize,
    /// Converged when an accepted step is below `step_tol · max(|Ω|, 1 rad/s)`.
    pub step_tol: f64,
}

impl Default for RefineOptions {
    fn default() -> Self {
        Self {
            max_iters: 50,
            step_tol: 1e-10,
        }
    }
}

/// Why [`refine`] stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    /// The gradient is at its rounding level, an undamped step fell below the tolerance, or
    /// no damped step decreases the cost.
    Converged,
    /// The start is a stationary point with a singular Jacobian (`Ω = 0`): nothing to do.
    Stationary,
    /// The iteration limit was reached first.
    MaxIters,
}

/// The result of [`refine`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refined {
    /// The refined `Ω` with its back-substituted `σ_L` and `Ω̇`.
    pub motion: Motion,
    /// Iterations used.
    pub iterations: usize,
    /// Final projected cost (χ² when noise levels were given).
    pub cost: f64,
    /// Why it stopped.
    pub termination: Termination,
}

/// Refines `Ω` from `start` for the raw sample `y` (stateless: the same inputs give the same
/// result). Errors only for a sample of the wrong length or with non-finite values, or a
/// non-finite start.
pub fn refine(
    proj: &Projection,
    y: &[f64],
    start: Vec3,
    opts: &RefineOptions,
) -> Result<Refined, ReconError> {
    let r = proj.reduce(y)?;
    refine_reduced(proj, &r, start, opts)
}

/// [`refine`] on an already reduced sample.
pub fn refine_reduced(
    proj: &Projection,
    r: &Reduced,
    start: Vec3,
    opts: &RefineOptions,
) -> Result<Refined, ReconError> {
    if !start.iter().all(|v| v.is_finite()) {
        return Err(ReconError::NonFinite {
            what: "the start of the refinement".into(),
        });
    }
    let mut omega = start;
    let mut model = Model::at(proj, r, &omega);
    let mut lambda = 1e-6;
    let mut nu = 2.0;
    let mut iterations = 0;
    let mut termination = Termination::MaxIters;
    while iterations < opts.max_iters {
        // A gradient within its own rounding error: no step can do better.
        if model.gradient.norm() <= 4.0 * model.gradient_rounding {
            termination = Termination::Converged;
            break;
        }
        iterations += 1;
        let d = Vec3::new(model.gn[0], model.gn[2], model.gn[5]);
        let dmax = d.max();
        if dmax == 0.0 {
            // J_r = 0 only at Ω = 0, where the gradient vanishes too.
            termination = Termination::Stationary;
            break;
        }
        // Marquardt scaling diag(J_rᵀJ_r), floored so that a vanishing column still damps.
        let damp = d.map(|v| v.max(1e-12 * dmax)) * lambda;
        // Newton on the exact Hessian where, damped, it is positive definite (quadratic
        // convergence, also for a non-zero residual); where it is indefinite (a flat valley of
        // a poorly resolved direction, noisy data) the damped Gauss–Newton matrix, positive
        // definite by construction, still gives a descent direction at a useful scale.
        let step = cholesky_solve(&model.hessian, &damp, &model.gradient)
            .map(|x| (-x, &model.hessian))
            .or_else(|| cholesky_solve(&model.gn, &damp, &model.gradient).map(|x| (-x, &model.gn)))
            .map(|(st, m)| {
                // Reduction of C/2 predicted by the damped quadratic model that gave the step.
                let curvature = quadratic(m, &st) + st.component_mul(&damp).dot(&st);
                (st, -(model.gradient.dot(&st) + 0.5 * curvature))
            });
        // The candidate's cost first; its derivatives only if the iteration goes on from it
        // (the last accepted step of a converging sample needs none).
        let next = step.map(|(st, pred)| (st, pred, Model::cost_at(proj, r, &(omega + st))));
        match next {
            // A decrease, or, once the model predicts less than the cost's own rounding error,
            // no increase beyond that rounding: there the comparison of costs cannot tell a
            // Newton step from a bad one, and refusing it stopped a noisy refinement with its
            // gradient still 2.6× above the test's stationarity bound (issue 12).
            Some((st, predicted, (cost, cost_rounding)))
                if cost < model.cost
                    || (predicted <= model.cost_rounding
                        && cost <= model.cost + model.cost_rounding + cost_rounding) =>
            {
                omega += st;
                if predicted <= model.cost_rounding {
                    // The model's own minimum, to the precision the cost can be compared at:
                    // the step was the last one worth taking.
                    model.cost = cost;
                    termination = Termination::Converged;
                    break;
                }
                // Nielsen's update of the damping from the gain ratio ρ = actual / predicted
                // reduction: a good model (ρ → 1) cuts λ by up to 3, a poor one keeps it. The
                // former ×0.1 on success and ×10 on failure oscillated between two values in
                // curved valleys, accepting every other step (seen: 50 iterations used up on
                // noisy data 0.4 rad/s along a valley, issue 12).
                let rho = 0.5 * (model.cost - cost) / predicted.max(f64::MIN_POSITIVE);
                lambda = (lambda * (1.0 / 3.0f64).max(1.0 - (2.0 * rho - 1.0).powi(3))).max(1e-15);
                nu = 2.0;
                if st.norm() <= opts.step_tol * omega.norm().max(1.0) && lambda <= 1e-3 {
                    model.cost = cost;
                    termination = Termination::Converged;
                    break;
                }
                model = Model::at(proj, r, &omega);
            }
            _ => {
                lambda *= nu;
                nu *= 2.0;
                if lambda > 1e12 {
                    // No damped step decreases the cost: a minimum to rounding precision.
                    termination = Termination::Converged;
                    break;
                }
            }
        }
    }
    Ok(Refined {
        motion: proj.back_substitute(r, &omega),
        iterations,
        cost: model.cost,
        termination,
    })
}

/// The local quadratic model of the projected cost `C = Σ_ℓ r_ℓ²`, halved: `C/2`, its
/// gradient `J_rᵀ r`, the Gauss–Newton matrix `J_rᵀ J_r` and the exact half Hessian `J_rᵀ J_r − 2 Σ_ℓ r_ℓ A_ℓ`, symmetric, kept as its
/// lower triangle.
struct Model {
    cost: f64,
    gradient: Vec3,
    /// Bound on the rounding error of `gradient`: `Σ_ℓ 4ε(|P_ℓ| + |ΩᵀA_ℓΩ|)·|∂r_ℓ/∂Ω|`.
    gradient_rounding: f64,
    /// Bound on the rounding error of `cost`: `Σ_ℓ 2|r_ℓ|·4ε(|P_ℓ| + |ΩᵀA_ℓΩ|)`.
    cost_rounding: f64,
    /// The Gauss–Newton matrix (its diagonal scales the damping; the matrix itself is the
    /// fallback where the damped Hessian is indefinite).
    gn: Lower3,
    hessian: Lower3,
}

/// The lower triangle of a symmetric 3×3 matrix: `[m₀₀, m₁₀, m₁₁, m₂₀, m₂₁, m₂₂]`.
type Lower3 = [f64; 6];

impl Model {
    fn at(proj: &Projection, r: &Reduced, w: &Vec3) -> Self {
        let mut cost = 0.0;
        let mut gradient = Vec3::zeros();
        let mut gradient_rounding = 0.0;
        let mut cost_rounding = 0.0;
        let mut gn = [0.0; 6];
        let mut curvature = [0.0; 6];
        for (a, &p) in proj.forms().iter().zip(&r.rhs) {
            let (lower, [awx, awy, awz], q) = form_at(a, w);
            let rl = p - q;
            // ∂r_ℓ/∂Ω = −2 A_ℓΩ, ∂²r_ℓ/∂Ω² = −2 A_ℓ.
            let (x, y, z) = (-2.0 * awx, -2.0 * awy, -2.0 * awz);
            let jnorm = (x * x + y * y + z * z).sqrt();
            let rounding = 4.0 * f64::EPSILON * (p.abs() + q.abs());
            gradient_rounding += rounding * jnorm;
            cost_rounding += 2.0 * rl.abs() * rounding;
            cost += rl * rl;
            gradient += Vec3::new(x * rl, y * rl, z * rl);
            for (g, v) in gn
                .iter_mut()
                .zip([x * x, y * x, y * y, z * x, z * y, z * z])
            {
                *g += v;
            }
            let s = 2.0 * rl;
            for (c, v) in curvature.iter_mut().zip(lower) {
                *c -= v * s;
            }
        }
        let mut hessian = curvature;
        for (h, g) in hessian.iter_mut().zip(gn) {
            *h += g;
        }
        Self {
            cost,
            gradient,
            gradient_rounding,
            cost_rounding,
            gn,
            hessian,
        }
    }
}

impl Model {
    /// The cost alone (the same sum as [`Model::at`]'s, bit for bit) and its rounding bound.
    fn cost_at(proj: &Projection, r: &Reduced, w: &Vec3) -> (f64, f64) {
        let mut cost = 0.0;
        let mut rounding = 0.0;
        for (a, &p) in proj.forms().iter().zip(&r.rhs) {
            let q = form_at(a, w).2;
            let rl = p - q;
            cost += rl * rl;
            rounding += 2.0 * rl.abs() * 4.0 * f64::EPSILON * (p.abs() + q.abs());
        }
        (cost, rounding)
    }
}

/// The lower triangle of the symmetric `A_ℓ`, `A_ℓΩ` and `ΩᵀA_ℓΩ`, written out (nalgebra's
/// generic 3×3 product was most of [`Model::at`]'s instructions).
#[inline(always)]
fn form_at(a: &kinematics::Mat3, w: &Vec3) -> (Lower3, [f64; 3], f64) {
    let lower = [
        a[(0, 0)],
        a[(1, 0)],
        a[(1, 1)],
        a[(2, 0)],
        a[(2, 1)],
        a[(2, 2)],
    ];
    let [a00, a10, a11, a20, a21, a22] = lower;
    let (wx, wy, wz) = (w.x, w.y, w.z);
    let awx = a00 * wx + a10 * wy + a20 * wz;
    let awy = a10 * wx + a11 * wy + a21 * wz;
    let awz = a20 * wx + a21 * wy + a22 * wz;
    let q = wx * awx + wy * awy + wz * awz;
    (lower, [awx, awy, awz], q)
}

/// `xᵀ M x` for the symmetric `M` held as its lower triangle.
fn quadratic(m: &Lower3, x: &Vec3) -> f64 {
    m[0] * x.x * x.x
        + m[2] * x.y * x.y
        + m[5] * x.z * x.z
        + 2.0 * (m[1] * x.y * x.x + m[3] * x.z * x.x + m[4] * x.z * x.y)
}

/// Solves `(M + diag(damp)) x = b` for a symmetric `M` (its lower triangle) by a Cholesky
/// factor, written out for 3×3; `None` when the damped matrix is not positive definite (a
/// pivot that is not `> 0`, NaN included), the rule of `nalgebra`'s `cholesky`.
fn cholesky_solve(m: &Lower3, damp: &Vec3, b: &Vec3) -> Option<Vec3> {
    let positive = |v: f64| (v > 0.0).then(|| v.sqrt());
    let l00 = positive(m[0] + damp.x)?;
    let l10 = m[1] / l00;
    let l20 = m[3] / l00;
    let l11 = positive(m[2] + damp.y - l10 * l10)?;
    let l21 = (m[4] - l20 * l10) / l11;
    let l22 = positive(m[5] + damp.z - l20 * l20 - l21 * l21)?;
    // L y = b, then Lᵀ x = y.
    let y0 = b.x / l00;
    let y1 = (b.y - l10 * y0) / l11;
    let y2 = (b.z - l20 * y0 - l21 * y1) / l22;
    let x2 = y2 / l22;
    let x1 = (y1 - l21 * x2) / l11;
    let x0 = (y0 - l10 * x1 - l20 * x2) / l00;
    Some(Vec3::new(x0, x1, x2))
}

/// Radii around a zero-residual point of the projected cost (a rate `Ω` that solves the
/// equations exactly, e.g. the truth on noise-free data), from [`basin`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Basin {
    /// Within this distance (rad/s) of `Ω` no other stationary point of the cost exists.
    pub unique: f64,
    /// From a start within this distance the cost is below its smallest value on the sphere of
    /// radius `unique`, so a descent method cannot reach another stationary point through a
    /// continuous path.
    pub start: f64,
}

/// The basin of a zero-residual point `omega` of the projected cost (exact data).
///
/// **Why a fixed fraction of `|Ω|` is not a basin.** With `δ` the offset from `Ω`, the residual
/// is exactly `r(Ω + δ) = (J + ½E(δ)) δ` with `J = J_r(Ω) = −2[A_ℓΩ]ᵀ` and `E(δ) = −2[A_ℓδ]ᵀ`,
/// and the gradient vanishes where `(J + E)ᵀ(J + ½E) δ = 0`. For `x ≠ 0`,
/// `⟨(J+E)x, (J+½E)x⟩ ≥ (|Jx| − |Ex|)(|Jx| − ½|Ex|) > 0` while `|Ex| < |Jx|`; since
/// `|Ex| ≤ 2‖A‖ |δ| |x|` (`‖A‖` the norm of the bilinear map `(x, y) ↦ [xᵀA_ℓy]`, bounded here
/// by `(Σ_ℓ ‖A_ℓ‖₂²)^{1/2}`), no stationary point other than `Ω` lies within
/// `ρ* = σ_min(J) / (2‖A‖)`. That radius is at most `|Ω| σ_min(J)/σ_max(J)`: near a poorly
/// resolved direction of `Ω` (small `σ_min`, common at N = 10) a *genuine local minimum* can
/// lie a few per cent of `|Ω|` from the truth. (Seen: `σ_min/σ_max = 0.028`, a minimum at 8.5 %
/// of `|Ω|` with positive-definite Hessian and cost 4.6e-6 on exact data — the failing seed of
/// the refinement's property test, which claimed a 20 % basin.) On the sphere `|δ| = ρ*` the
/// cost is at least `(σ_min ρ*/2)²`; a start with `(σ_max + ‖A‖ r) r < σ_min ρ*/2` has less, so
/// a descent method starting there stays inside.
pub fn basin(proj: &Projection, omega: &Vec3) -> Basin {
    let eig = nalgebra::SymmetricEigen::new(proj.normal_matrix(omega)).eigenvalues;
    let (smin, smax) = (eig.min().max(0.0).sqrt(), eig.max().max(0.0).sqrt());
    let a = proj
        .forms()
        .iter()
        .map(|a| {
            let e = nalgebra::SymmetricEigen::new(*a).eigenvalues;
            e.amax().powi(2)
        })
        .sum::<f64>()
        .sqrt();
    if a == 0.0 || smin == 0.0 {
        return Basin {
            unique: 0.0,
            start: 0.0,
        };
    }
    let unique = smin / (2.0 * a);
    // Positive root of a r² + σ_max r − σ_min ρ*/2 = 0, written without cancellation.
    let c = smin * unique / 2.0;
    let start = 2.0 * c / (smax + (smax * smax + 4.0 * a * c).sqrt());
    Basin { unique, start }
}

/// The tracked maximum-likelihood solver (`--solver ml`).
#[derive(Debug)]
pub struct MlSolver {
    proj: Projection,
    opts: RefineOptions,
    reduced: Reduced,
    first: FirstStart,
    prev: Option<(f64, Motion)>,
}

/// How the first sample is started.
#[derive(Debug)]
enum FirstStart {
    /// From the given initial rate.
    Rate(Vec3),
    /// From the linear estimate (no initial rate, `N ≥ 12`).
    Linear(Box<LinearSolver>),
}

impl MlSolver {
    /// Sets up the solver for `layout`. `opts.noise` weights the sensors; `opts.initial_rate`
    /// starts the first sample, and is required for `N < 12` (see the module doc).
    pub fn new(layout: &Layout, opts: &Options) -> Result<Self, ReconError> {
        if layout.len() < 9 {
            return Err(ReconError::TooFewSensors {
                solver: "ml".into(),
                need: 9,
                have: layout.len(),
            });
        }
        opts.check(layout)?;
        let independent = crate::class::require_rate_resolved(layout, "ml")?;
        let proj = Projection::new(layout, opts.noise.as_deref())?;
        let first = match opts.initial_rate {
            Some(w) => FirstStart::Rate(w),
            None if independent < 12 => {
                return Err(ReconError::bad_option(
                    "the initial rate",
                    "none",
                    format!(
                        "the ml solver needs an initial rate for a layout of {} (below 12 \
                         independent sensors the first branch cannot be chosen locally); give one \
                         or use the auto solver",
                        crate::class::count_sensors(layout.len(), independent)
                    ),
                ));
            }
            None => FirstStart::Linear(Box::new(LinearSolver::new(layout, opts)?)),
        };
        let reduced = Reduced {
            p: vec![0.0; proj.sensors()],
            rhs: vec![0.0; proj.equations()],
        };
        Ok(Self {
            proj,
            opts: RefineOptions::default(),
            reduced,
            first,
            prev: None,
        })
    }
}

impl Solver for MlSolver {
    fn name(&self) -> &str {
        "ml"
    }

    fn step(&mut self, t: f64, y: &[f64]) -> Result<Estimate, ReconError> {
        self.proj.reduce_into(y, &mut self.reduced)?;
        let start = match self.prev {
            Some((tp, mp)) => mp.ang_rate + mp.ang_accel * (t - tp),
            None => match &mut self.first {
                FirstStart::Rate(w) => *w,
                FirstStart::Linear(lin) => lin.step(t, y)?.motion.ang_rate,
            },
        };
        let r = refine_reduced(&self.proj, &self.reduced, start, &self.opts)?;
        self.prev = Some((t, r.motion));
        Ok(Estimate {
            motion: r.motion,
            branches: 2,
            separation: 2.0 * r.motion.ang_rate.norm(),
        })
    }

    /// A local refinement cannot re-acquire after a gap (Ω may have moved to another basin):
    /// the driver refuses the record there; `auto` re-acquires.
    fn gap(&mut self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::h_matrix;
    use crate::sequence::{Driver, PerSample};
    use kinematics::Sensor;
    use nalgebra::DMatrix;
    use proptest::prelude::*;
    use simgen::{SensorNoise, sensor_outputs};

    /// A random direction times `frac·|ω|`: a start within a ball around the truth.
    fn offset(omega: &Vec3, dir: &Vec3, frac: f64) -> Vec3 {
        omega + dir.normalize() * (frac * omega.norm())
    }

    /// Central differences of the projected cost.
    fn fd_gradient(proj: &Projection, r: &Reduced, w: &Vec3, h: f64) -> Vec3 {
        Vec3::from_fn(|k, _| {
            let mut e = Vec3::zeros();
            e[k] = h;
            (proj.cost(r, &(w + e)) - proj.cost(r, &(w - e))) / (2.0 * h)
        })
    }

    /// `‖J_r‖_F · ‖r‖`: the scale of the gradient `2J_rᵀr` at `w`.
    fn gradient_scale(proj: &Projection, r: &Reduced, w: &Vec3) -> f64 {
        proj.normal_matrix(w).trace().sqrt() * proj.cost(r, w).sqrt()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// For N ≥ 10, on exact data a start within the proven basin of [`basin`] converges to
        /// the truth, and a start within 20 % of |Ω| (no basin claimed: see [`basin`]) to the
        /// truth or to a genuine stationary point outside the uniqueness radius (or stops at the
        /// iteration cap, never raising the cost); on noisy data a start from inside the exact
        /// data's basin converges to a stationary point of the projected residual on the truth's
        /// side.
        #[test]
        fn refine_converges_to_truth_and_stationary_points(
            (layout, truth, dir, frac, inner, seed) in (10usize..=16).prop_flat_map(|n| (
                testkit::layout(n, 0.3),
                testkit::motion(10.0, 20.0, 5.0),
                testkit::unit_vec3(),
                0.0..0.2f64,
                0.0..1.0f64,
                any::<u64>(),
            ))
        ) {
            prop_assume!(truth.ang_rate.norm() > 1.0);
            let proj = match Projection::new(&layout, None) {
                Ok(p) => p,
                Err(ReconError::IllConditioned { .. }) => return Err(TestCaseError::reject("ill-conditioned H")),
                Err(e) => return Err(TestCaseError::fail(e.to_string())),
            };
            let start = offset(&truth.ang_rate, &dir, frac);
            let opts = RefineOptions::default();
            let w = truth.ang_rate.norm();
            let y = layout.outputs(&truth);
            let exact = proj.reduce(&y).unwrap();
            let b = basin(&proj, &truth.ang_rate);

            // Exact data from inside the proven basin: the truth.
            let near = truth.ang_rate + dir * (inner * b.start);
            let r = refine(&proj, &y, near, &opts).unwrap();
            prop_assert_eq!(r.termination, Termination::Converged, "exact: {:?} truth {} start {}", r, truth.ang_rate, near);
            // Quadratic convergence leaves the last step's square: far below 1e-9 relative.
            prop_assert!((r.motion.ang_rate - truth.ang_rate).norm() <= 1e-9 * w, "got {} truth {} start {} iters {} cost {}", r.motion.ang_rate, truth.ang_rate, near, r.iterations, r.cost);
            // σ_L, Ω̇ by back-substitution: relative to the output scale (|Ω|²·0.3 m + inputs).
            let scale = 1.0 + truth.accel.norm() + truth.ang_accel.norm() + w * w;
            prop_assert!((r.motion.accel - truth.accel).norm() <= 1e-7 * scale);
            prop_assert!((r.motion.ang_accel - truth.ang_accel).norm() <= 1e-6 * scale);

            // Exact data from 20 %: outside the proven basin only descent is promised. The
            // cost never rises; a stop reported as converged away from the truth is a true
            // stationary point that the uniqueness radius does not forbid (the theorem of
            // `basin` is what can fail here); the iteration cap may be reached in a flat valley.
            let r = refine(&proj, &y, start, &opts).unwrap();
            prop_assert!(r.cost <= proj.cost(&exact, &start));
            let d = (r.motion.ang_rate - truth.ang_rate).norm();
            if r.termination == Termination::Converged && d > 1e-9 * w {
                let wh = r.motion.ang_rate;
                prop_assert!(d >= b.unique, "stationary point at {d} inside the unique radius {}", b.unique);
                let g = proj.gradient(&exact, &wh).norm();
                prop_assert!(g <= 1e-6 * gradient_scale(&proj, &exact, &wh), "gradient {g}");
            }
            prop_assert!(r.termination != Termination::Stationary);

            // Noisy data: a stationary point, checked against central differences.
            let noisy = &sensor_outputs(&layout, &[truth], SensorNoise::Gaussian { sigma: 0.01 }, seed)[0];
            let red = proj.reduce(noisy).unwrap();
            let r = refine_reduced(&proj, &red, near, &opts).unwrap();
            prop_assert_eq!(r.termination, Termination::Converged, "noisy: {:?} truth {} start {}", r, truth.ang_rate, near);
            let wh = r.motion.ang_rate;
            let g_scale = gradient_scale(&proj, &red, &wh);
            // h = 1e-6·|Ω|: the truncation error h²/6·|∂³C| with |∂³C| ≲ 24·m·|A|²·|Ω| (about
            // 1e2 here) is ~1e-10, and the rounding error ε·C/h ~ 1e-13: both far below
            // 1e-5·‖J‖‖r‖ ~ 1e-6.
            let fd = fd_gradient(&proj, &red, &wh, 1e-6 * wh.norm());
            let an = proj.gradient(&red, &wh);
            prop_assert!(an.norm() <= 1e-6 * g_scale, "analytic gradient {} vs scale {}", an.norm(), g_scale);
            prop_assert!(fd.norm() <= 1e-5 * g_scale, "fd gradient {} vs scale {}", fd.norm(), g_scale);
            prop_assert!((r.cost - proj.cost(&red, &wh)).abs() <= 1e-12 * (1.0 + r.cost));
            // The same branch as the truth: the error is noise-sized, not the distance 2|Ω|
            // to the mirror branch (0.01 m/s² noise, levers ≥ 0.01 m: far below |Ω|/2).
            prop_assert!((wh - truth.ang_rate).norm() < 0.5 * w);
        }

        /// The analytic gradient of the projected cost against central differences, anywhere.
        #[test]
        fn gradient_matches_finite_differences(
            layout in testkit::layout(11, 0.3),
            truth in testkit::motion(10.0, 20.0, 5.0),
            w in testkit::vec3(5.0),
        ) {
            prop_assume!(w.norm() > 0.5);
            let Ok(proj) = Projection::new(&layout, None) else {
                return Err(TestCaseError::reject("ill-conditioned H"));
            };
            let red = proj.reduce(&layout.outputs(&truth)).unwrap();
            let h = 1e-5 * w.norm();
            let fd = fd_gradient(&proj, &red, &w, h);
            let an = proj.gradient(&red, &w);
            // The cost is a quartic: the central difference is exact up to h²·|∂³C|/6 and
            // rounding ε·C/h, both below 1e-6 of the gradient's scale ‖J‖‖r‖ + ‖J‖².
            let scale = gradient_scale(&proj, &red, &w) + proj.normal_matrix(&w).trace();
            prop_assert!((fd - an).norm() <= 1e-6 * scale, "fd {fd} analytic {an}");
        }

        /// The projected cost equals the full weighted least-squares residual minimised over
        /// (σ_L, Ω̇) by an independent dense solve, and back-substitution gives its minimiser.
        #[test]
        fn projection_equals_full_least_squares(
            layout in testkit::layout(12, 0.3),
            truth in testkit::motion(10.0, 20.0, 5.0),
            w in testkit::vec3(5.0),
            sig in proptest::collection::vec(0.005..0.05f64, 12),
            seed in any::<u64>(),
        ) {
            let Ok(proj) = Projection::new(&layout, Some(&sig)) else {
                return Err(TestCaseError::reject("ill-conditioned H"));
            };
            let y = &sensor_outputs(&layout, &[truth], SensorNoise::Gaussian { sigma: 0.02 }, seed)[0];
            let red = proj.reduce(y).unwrap();
            let n = layout.len();
            let h = h_matrix(&layout);
            let hw = DMatrix::from_fn(n, 6, |j, k| h[(j, k)] / sig[j]);
            let d = nalgebra::DVector::from_fn(n, |j, _| {
                let s = &layout.sensors()[j];
                (y[j] - s.ideal(&Motion::new(Vec3::zeros(), Vec3::zeros(), w))) / sig[j]
            });
            let x = hw.clone().svd(true, true).solve(&d, 1e-14).unwrap();
            let full = (&d - &hw * &x).norm_squared();
            let c = proj.cost(&red, &w);
            prop_assert!((c - full).abs() <= 1e-9 * (1.0 + full), "projected {c} full {full}");
            let m = proj.back_substitute(&red, &w);
            let xs = m.to_array();
            let xscale = 1.0 + x.norm();
            for k in 0..6 {
                prop_assert!((xs[k] - x[k]).abs() <= 1e-9 * xscale);
            }
        }
    }

    fn record(n: usize, seed: u64) -> (Layout, Vec<f64>, Vec<Motion>) {
        let layout = simgen::random_layout(n, 0.3, seed);
        let profile = simgen::MotionProfile::random_sines(seed, 3, 5.0, 10.0, 2.0);
        let opts = simgen::MotionOptions {
            samples: 400,
            dt: 0.002,
            initial_rate: Vec3::new(3.0, -2.0, 4.0),
            integrator: simgen::Integrator::Exact,
            ..simgen::MotionOptions::paper()
        };
        let rec = simgen::generate_motion(&profile, &opts).unwrap();
        (layout, rec.t, rec.motion)
    }

    #[test]
    fn solver_tracks_exact_record() {
        for (n, init) in [(9, true), (10, true), (12, false), (24, false)] {
            let (layout, t, motion) = record(n, 11 + n as u64);
            let opts = Options::new().with_initial_rate(init.then_some(motion[0].ang_rate));
            let mut s = MlSolver::new(&layout, &opts).unwrap();
            for (ti, m) in t.iter().zip(&motion) {
                let e = s.step(*ti, &layout.outputs(m)).unwrap();
                // Exact data: each sample converges to the truth (relative to |Ω| ≈ 5 rad/s).
                assert!(
                    (e.motion.ang_rate - m.ang_rate).norm() < 1e-8 * m.ang_rate.norm(),
                    "n = {n}, t = {ti}: {} vs {}",
                    e.motion.ang_rate,
                    m.ang_rate
                );
                assert!((e.motion.ang_accel - m.ang_accel).norm() < 1e-6);
            }
        }
    }

    #[test]
    fn refusals_are_named() {
        let small = simgen::random_layout(8, 0.3, 1);
        assert!(matches!(
            MlSolver::new(&small, &Options::new().with_initial_rate(Vec3::x())),
            Err(ReconError::TooFewSensors {
                need: 9,
                have: 8,
                ..
            })
        ));
        let nine = simgen::random_layout(9, 0.3, 1);
        let e = MlSolver::new(&nine, &Options::default()).unwrap_err();
        assert!(
            matches!(e, ReconError::BadOption { ref reason, .. } if reason.contains("initial rate")),
            "{e}"
        );
        let bad_noise = Options::new()
            .with_initial_rate(Vec3::x())
            .with_noise(vec![0.01; 8]);
        assert!(matches!(
            MlSolver::new(&nine, &bad_noise),
            Err(ReconError::BadOption { .. })
        ));
        let neg_noise = Options::new()
            .with_initial_rate(Vec3::x())
            .with_noise(vec![-0.01; 9]);
        assert!(matches!(
            MlSolver::new(&nine, &neg_noise),
            Err(ReconError::BadOption { .. })
        ));
        // All sensors at the origin: no lever arms, H has rank 3.
        let flat = Layout::new(
            (0..10)
                .map(|i| {
                    Sensor::new(
                        format!("a{i}"),
                        Vec3::zeros(),
                        Vec3::new(1.0, i as f64, (i * i) as f64),
                    )
                    .unwrap()
                })
                .collect(),
        )
        .unwrap();
        assert!(matches!(
            Projection::new(&flat, None),
            Err(ReconError::RankDeficient {
                rank: 3,
                need: 6,
                ..
            })
        ));

        let opts = Options::new().with_initial_rate(Vec3::x());
        let mut s = MlSolver::new(&nine, &opts).unwrap();
        assert!(matches!(
            s.step(0.0, &[0.0; 8]),
            Err(ReconError::WrongLength {
                expected: 9,
                got: 8
            })
        ));
        let mut y = vec![0.0; 9];
        y[3] = f64::NAN;
        assert!(matches!(s.step(0.0, &y), Err(ReconError::NonFinite { .. })));
        // The time check lives in the driver.
        let mut d = Driver::new(PerSample::new(Box::new(s)), 9);
        let mut out = Vec::new();
        d.push(1.0, &[0.0; 9], &mut out).unwrap();
        assert!(matches!(
            d.push(1.0, &[0.0; 9], &mut out),
            Err(ReconError::TimeNotIncreasing { .. })
        ));
        assert!(
            refine(
                &Projection::new(&nine, None).unwrap(),
                &[0.0; 9],
                Vec3::new(f64::NAN, 0.0, 0.0),
                &RefineOptions::default()
            )
            .is_err()
        );
    }

    #[test]
    fn instrument_errors_are_removed() {
        let base = simgen::random_layout(10, 0.3, 4);
        let layout = Layout::new(
            base.sensors()
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    s.with_instrument(0.1 * i as f64 - 0.3, 1.0 + 0.01 * i as f64 - 0.05)
                        .unwrap()
                })
                .collect(),
        )
        .unwrap();
        let truth = Motion::new(
            Vec3::new(0.5, 1.0, 9.8),
            Vec3::new(-3.0, 2.0, 1.0),
            Vec3::new(1.0, 2.0, -4.0),
        );
        let proj = Projection::new(&layout, None).unwrap();
        let r = refine(
            &proj,
            &layout.outputs(&truth),
            truth.ang_rate * 0.9,
            &RefineOptions::default(),
        )
        .unwrap();
        assert!((r.motion.ang_rate - truth.ang_rate).norm() < 1e-9);
        assert!((r.motion.accel - truth.accel).norm() < 1e-8);
    }

    /// The written-out 3×3 Cholesky solve against `nalgebra`'s (an independent route) on
    /// random symmetric matrices `GGᵀ + μI` with damping: the same solution to 1e-12 relative
    /// to `|x|·cond` (both are backward stable, so they differ by rounding times the
    /// condition number, which is kept below 1e4 here), and `None` exactly when `nalgebra`
    /// refuses (an indefinite matrix, or NaN).
    #[test]
    fn cholesky_solve_matches_nalgebra() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut refused = 0;
        for k in 0..2000 {
            let g = nalgebra::Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            // Every fourth matrix indefinite: a symmetric matrix with a negative shift.
            let shift = if k % 4 == 0 { -1.5 } else { 0.05 };
            let m = g * g.transpose() + nalgebra::Matrix3::identity() * shift;
            let damp = Vec3::from_fn(|_, _| rng.random_range(0.0..0.1));
            let b = Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let lower = [
                m[(0, 0)],
                m[(1, 0)],
                m[(1, 1)],
                m[(2, 0)],
                m[(2, 1)],
                m[(2, 2)],
            ];
            let full = m + nalgebra::Matrix3::from_diagonal(&damp);
            let ours = cholesky_solve(&lower, &damp, &b);
            match full.cholesky() {
                Some(chol) => {
                    let x = chol.solve(&b);
                    let ours = ours.expect("positive definite: solved");
                    let e = nalgebra::SymmetricEigen::new(full).eigenvalues;
                    let cond = e.max() / e.min();
                    if cond < 1e4 {
                        assert!(
                            (ours - x).norm() <= 1e-12 * cond * x.norm(),
                            "{ours} vs {x}"
                        );
                    }
                }
                None => {
                    refused += 1;
                    assert!(ours.is_none(), "{full}");
                }
            }
        }
        assert!(
            refused > 100,
            "the indefinite cases were exercised ({refused})"
        );
        let nan = [f64::NAN, 0.0, 1.0, 0.0, 0.0, 1.0];
        assert!(cholesky_solve(&nan, &Vec3::zeros(), &Vec3::x()).is_none());
    }
}
