//! The `ml` solver: maximum likelihood for `N ≥ 9` by variable projection.
//!
//! # The estimate
//!
//! With calibrated outputs `p_j = (y_j − b_j)/k_j` and independent Gaussian noise of standard
//! deviation `σ_j/|k_j|` on `p_j`, the negative log-likelihood of one sample is, up to a
//! constant, `‖W^{1/2}(p − H[σ_L; Ω̇] − q(Ω))‖²` with `W = diag(k_j²/σ_j²)`, `H_j = [s_jᵀ c_jᵀ]`
//! and `q_j(Ω) = Ωᵀ M_j Ω` (NOTES §4). For fixed `Ω` the minimum over `(σ_L, Ω̇)` is linear least
//! squares, so the problem reduces to three unknowns (a *variable projection*):
//!
//! ```text
//! min_Ω ‖(I − H_w H_w⁺) W^{1/2} (p − q(Ω))‖² = min_Ω Σ_ℓ (P_ℓ − Ωᵀ A_ℓ Ω)²,
//! H_w = W^{1/2} H = U S Vᵀ,  K = U[:, 6..N],  B = Kᵀ W^{1/2},  P = B p,  A_ℓ = Σ_j B_ℓj M_j.
//! ```
//!
//! `H` does not depend on `Ω`, so the projected residual `r_ℓ = P_ℓ − ΩᵀA_ℓΩ` has the exact
//! Jacobian `∂r_ℓ/∂Ω = −2 (A_ℓΩ)ᵀ` and the cost `‖r‖²` the gradient `−4 Σ_ℓ r_ℓ A_ℓ Ω`. [`refine`]
//! minimises it by Levenberg–Marquardt (Marquardt's diagonal scaling, each step a Householder
//! least-squares solve of the damped 3-column system, never the normal equations), then
//! back-substitutes `[σ_L; Ω̇] = H_w⁺ W^{1/2} (p − q(Ω))`. Without noise levels every weight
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

use kinematics::{Layout, Mat3, Motion, Vec3};
use nalgebra::DMatrix;

use crate::crb::{check_noise, full_svd, h_matrix};
use crate::linear::LinearSolver;
use crate::{Estimate, Options, ReconError, Solver};

/// Largest condition number of the weighted `H` accepted (beyond it the back-substitution of
/// `σ_L, Ω̇` loses more than half the digits of the data).
pub const MAX_CONDITION: f64 = 1e8;

/// A layout set up for the projected residual: calibration, weights and the `A_ℓ` of the
/// module doc.
#[derive(Clone, Debug)]
pub struct Projection {
    bias: Vec<f64>,
    scale: Vec<f64>,
    /// `M_j` per sensor.
    m: Vec<Mat3>,
    /// `B = Kᵀ W^{1/2}`, (N−6)×N.
    b: DMatrix<f64>,
    /// `A_ℓ`, one per row of `B`.
    a: Vec<Mat3>,
    /// `E = H_w⁺ W^{1/2}`, 6×N.
    e: DMatrix<f64>,
}

/// A sample reduced to the projected problem.
#[derive(Clone, Debug, PartialEq)]
pub struct Reduced {
    /// Calibrated outputs `p_j = (y_j − b_j)/k_j`.
    pub p: Vec<f64>,
    /// Projected data `P = B p`.
    pub rhs: Vec<f64>,
}

impl Projection {
    /// Sets up `layout` with optional per-sensor noise `noise` (m/s² on the raw outputs, layout
    /// order; `None` weights every sensor alike). Refuses `N < 9`, a rank-deficient `H` and a
    /// weighted `H` with condition number above [`MAX_CONDITION`].
    pub fn new(layout: &Layout, noise: Option<&[f64]>) -> Result<Self, ReconError> {
        let n = layout.len();
        if n < 9 {
            return Err(ReconError::TooFewSensors {
                solver: "ml".into(),
                need: 9,
                have: n,
            });
        }
        if let Some(sig) = noise {
            check_noise(layout, sig)?;
        }
        let sensors = layout.sensors();
        let sw: Vec<f64> = sensors
            .iter()
            .enumerate()
            .map(|(j, s)| s.scale().abs() / noise.map_or(1.0, |v| v[j]))
            .collect();
        let mut hw = h_matrix(layout);
        for (j, w) in sw.iter().enumerate() {
            hw.row_mut(j).scale_mut(*w);
        }
        let (u, s, v) = full_svd(&hw);
        let tol = n as f64 * f64::EPSILON * s[0];
        let rank = s.iter().filter(|x| **x > tol).count();
        if rank < 6 {
            return Err(ReconError::RankDeficient {
                matrix: "H = [s c]".into(),
                rank,
                need: 6,
                reason: "σ_L and Ω̇ cannot be separated from the data (sensitive directions or \
                         lever arms do not span space)"
                    .into(),
            });
        }
        let cond = s[0] / s[5];
        if cond > MAX_CONDITION {
            return Err(ReconError::IllConditioned {
                matrix: "H = [s c]".into(),
                cond,
                limit: MAX_CONDITION,
            });
        }
        let m_eq = n - 6;
        let b = DMatrix::from_fn(m_eq, n, |l, j| u[(j, 6 + l)] * sw[j]);
        let m: Vec<Mat3> = sensors.iter().map(|s| s.quadratic_form()).collect();
        let a = (0..m_eq)
            .map(|l| (0..n).fold(Mat3::zeros(), |acc, j| acc + m[j] * b[(l, j)]))
            .collect();
        // E = V S⁻¹ U₁ᵀ W^{1/2}.
        let e = DMatrix::from_fn(6, n, |r, j| {
            (0..6).map(|k| v[(r, k)] * u[(j, k)] / s[k]).sum::<f64>() * sw[j]
        });
        Ok(Self {
            bias: sensors.iter().map(|s| s.bias()).collect(),
            scale: sensors.iter().map(|s| s.scale()).collect(),
            m,
            b,
            a,
            e,
        })
    }

    /// Number of sensors `N`.
    pub fn sensors(&self) -> usize {
        self.bias.len()
    }

    /// Number of projected equations `N − 6`.
    pub fn equations(&self) -> usize {
        self.a.len()
    }

    /// The projected quadratic forms `A_ℓ`.
    pub fn forms(&self) -> &[Mat3] {
        &self.a
    }

    /// Calibrates and projects raw outputs `y` (layout order).
    pub fn reduce(&self, y: &[f64]) -> Result<Reduced, ReconError> {
        let mut r = Reduced {
            p: vec![0.0; self.sensors()],
            rhs: vec![0.0; self.equations()],
        };
        self.reduce_into(y, &mut r)?;
        Ok(r)
    }

    /// [`Projection::reduce`] into existing buffers (no allocation).
    pub fn reduce_into(&self, y: &[f64], out: &mut Reduced) -> Result<(), ReconError> {
        let n = self.sensors();
        if y.len() != n {
            return Err(ReconError::WrongLength {
                expected: n,
                got: y.len(),
            });
        }
        if let Some(j) = y.iter().position(|v| !v.is_finite()) {
            return Err(ReconError::NonFinite {
                what: format!("output {} of the sample", j + 1),
            });
        }
        out.p.resize(n, 0.0);
        out.rhs.resize(self.equations(), 0.0);
        for j in 0..n {
            out.p[j] = (y[j] - self.bias[j]) / self.scale[j];
        }
        for (l, r) in out.rhs.iter_mut().enumerate() {
            *r = (0..n).map(|j| self.b[(l, j)] * out.p[j]).sum();
        }
        Ok(())
    }

    /// The projected cost `Σ_ℓ (P_ℓ − ΩᵀA_ℓΩ)²` at `omega`.
    pub fn cost(&self, r: &Reduced, omega: &Vec3) -> f64 {
        self.a
            .iter()
            .zip(&r.rhs)
            .map(|(a, p)| (p - omega.dot(&(a * omega))).powi(2))
            .sum()
    }

    /// The gradient of [`Projection::cost`] with respect to `Ω`.
    pub fn gradient(&self, r: &Reduced, omega: &Vec3) -> Vec3 {
        self.a.iter().zip(&r.rhs).fold(Vec3::zeros(), |g, (a, p)| {
            let aw = a * omega;
            g - aw * (4.0 * (p - omega.dot(&aw)))
        })
    }

    /// `J_rᵀ J_r = 4 Σ_ℓ (A_ℓΩ)(A_ℓΩ)ᵀ`: the Gauss–Newton matrix, and the inverse Cramér–Rao
    /// bound on `Ω` when the weights are the inverse noise variances.
    pub fn normal_matrix(&self, omega: &Vec3) -> Mat3 {
        self.a.iter().fold(Mat3::zeros(), |n, a| {
            let aw = a * omega;
            n + aw * aw.transpose() * 4.0
        })
    }

    /// `(σ_L, Ω̇) = H_w⁺ W^{1/2} (p − q(Ω))` and the full motion at `omega`.
    pub fn back_substitute(&self, r: &Reduced, omega: &Vec3) -> Motion {
        let mut x = [0.0; 6];
        for (j, (m, p)) in self.m.iter().zip(&r.p).enumerate() {
            let d = p - omega.dot(&(m * omega));
            for (k, xk) in x.iter_mut().enumerate() {
                *xk += self.e[(k, j)] * d;
            }
        }
        Motion::new(
            Vec3::new(x[0], x[1], x[2]),
            Vec3::new(x[3], x[4], x[5]),
            *omega,
        )
    }
}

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
    /// The step (or the decrease of the cost) fell below the tolerance.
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
    let m = proj.equations();
    let mut omega = start;
    let mut res = vec![0.0; m];
    let mut jac = vec![[0.0; 3]; m];
    let eval = |w: &Vec3, res: &mut [f64], jac: &mut [[f64; 3]]| -> f64 {
        let mut c = 0.0;
        for ((a, p), (rl, jl)) in proj.a.iter().zip(&r.rhs).zip(res.iter_mut().zip(jac)) {
            let aw = a * w;
            *rl = p - w.dot(&aw);
            *jl = [-2.0 * aw.x, -2.0 * aw.y, -2.0 * aw.z];
            c += *rl * *rl;
        }
        c
    };
    let mut cost = eval(&omega, &mut res, &mut jac);
    let mut lambda = 1e-6;
    let mut iterations = 0;
    let mut termination = Termination::MaxIters;
    let mut rows = Vec::with_capacity(m + 3);
    let mut rhs = Vec::with_capacity(m + 3);
    let mut tres = vec![0.0; m];
    let mut tjac = vec![[0.0; 3]; m];
    while iterations < opts.max_iters {
        iterations += 1;
        // Marquardt scaling: D² = diag(JᵀJ), floored so that a vanishing column still damps.
        let mut d2 = [0.0f64; 3];
        for jl in &jac {
            for k in 0..3 {
                d2[k] += jl[k] * jl[k];
            }
        }
        let dmax = d2.iter().cloned().fold(0.0, f64::max);
        if dmax == 0.0 {
            termination = Termination::Stationary;
            break;
        }
        rows.clear();
        rhs.clear();
        rows.extend_from_slice(&jac);
        rhs.extend(res.iter().map(|v| -v));
        for k in 0..3 {
            let mut row = [0.0; 3];
            row[k] = (lambda * d2[k].max(1e-12 * dmax)).sqrt();
            rows.push(row);
            rhs.push(0.0);
        }
        let Some(step) = lstsq3(&mut rows, &mut rhs) else {
            lambda *= 10.0;
            continue;
        };
        let cand = omega + step;
        let c = eval(&cand, &mut tres, &mut tjac);
        if c <= cost {
            let decrease = cost - c;
            omega = cand;
            cost = c;
            std::mem::swap(&mut res, &mut tres);
            std::mem::swap(&mut jac, &mut tjac);
            lambda = (lambda * 0.1).max(1e-15);
            if step.norm() <= opts.step_tol * omega.norm().max(1.0)
                || decrease <= 1e-15 * cost
            {
                termination = Termination::Converged;
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                // No descent is possible along any damped step: a (numerical) minimum.
                termination = Termination::Converged;
                break;
            }
        }
    }
    Ok(Refined {
        motion: proj.back_substitute(r, &omega),
        iterations,
        cost,
        termination,
    })
}

/// Least squares `min ‖A x − b‖` for a tall `L×3` matrix by Householder QR, in place.
/// `None` when `A` is numerically rank deficient.
fn lstsq3(a: &mut [[f64; 3]], b: &mut [f64]) -> Option<Vec3> {
    let l = a.len();
    let scale = a
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0f64, |s, v| s.max(v.abs()));
    let mut diag = [0.0; 3];
    for k in 0..3 {
        let norm = (k..l).map(|i| a[i][k] * a[i][k]).sum::<f64>().sqrt();
        if norm <= 1e-14 * scale || norm == 0.0 {
            return None;
        }
        let alpha = if a[k][k] > 0.0 { -norm } else { norm };
        // v = x − α e_k, stored in column k (rows k..l).
        a[k][k] -= alpha;
        let vnorm2: f64 = (k..l).map(|i| a[i][k] * a[i][k]).sum();
        for c in k + 1..3 {
            let dot: f64 = (k..l).map(|i| a[i][k] * a[i][c]).sum();
            let f = 2.0 * dot / vnorm2;
            for i in k..l {
                a[i][c] -= f * a[i][k];
            }
        }
        let dot: f64 = (k..l).map(|i| a[i][k] * b[i]).sum();
        let f = 2.0 * dot / vnorm2;
        for i in k..l {
            b[i] -= f * a[i][k];
        }
        diag[k] = alpha;
    }
    let mut x = [0.0; 3];
    for k in (0..3).rev() {
        let s: f64 = (k + 1..3).map(|c| a[k][c] * x[c]).sum();
        x[k] = (b[k] - s) / diag[k];
    }
    Some(Vec3::new(x[0], x[1], x[2]))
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
        let proj = Projection::new(layout, opts.noise.as_deref())?;
        let first = match opts.initial_rate {
            Some(w) if !w.iter().all(|v| v.is_finite()) => {
                return Err(ReconError::NonFinite {
                    what: "the initial rate".into(),
                });
            }
            Some(w) => FirstStart::Rate(w),
            None if layout.len() < 12 => {
                return Err(ReconError::BadOption(format!(
                    "the ml solver needs an initial rate for a layout of {} sensors (below 12 \
                     the first branch cannot be chosen locally); give one or use the auto solver",
                    layout.len()
                )));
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
        if !t.is_finite() {
            return Err(ReconError::NonFinite {
                what: "the sample time".into(),
            });
        }
        self.proj.reduce_into(y, &mut self.reduced)?;
        let start = match self.prev {
            Some((tp, mp)) => {
                if t <= tp {
                    return Err(ReconError::TimeNotIncreasing { t, previous: tp });
                }
                mp.ang_rate + mp.ang_accel * (t - tp)
            }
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
}
