//! One iterated extended Kalman filter on the state `x = (Ω, τΩ̇)`: prediction by the
//! integrated-white-jerk model, the Gauss–Newton (iterated) update on the posterior, the
//! innovation gate, and the terms of the innovation likelihood.
//!
//! With the time unit `τ` (the record's first interval) and `u = dt/τ`, the scaled model is
//! `F = [[I, u I], [0, I]]`, `Q = q̃ [[dt³/3, τdt²/2], [τdt²/2, τ²dt]] ⊗ I₃` (`q̃ = q/λ`, the
//! jerk density per unit noise variance). The update minimises
//! `‖z − h(x)‖² + ‖x − x̄‖²_{P̄⁻¹}` by Gauss–Newton: `Λ_i = P̄⁻¹ + J_iᵀJ_i`,
//! `x_{i+1} = x_i + Λ_i⁻¹ (J_iᵀ r_i − P̄⁻¹ (x_i − x̄))`, to convergence (at most
//! [`MAX_ITERATIONS`]); the posterior covariance is `Λ⁻¹` at the last iterate. The minimum
//! cost `c` is the normalised innovation squared of the nonlinear model (exactly `νᵀS⁻¹ν` for a
//! linear one) and `log det S̃ = log det Λ + log det P̄` (matrix determinant lemma), so the
//! Laplace approximation of `−2 log p(z_k | z_{<k})` is `c/λ + m log λ + log det S̃` up to a
//! constant.

use kinematics::Vec3;

use super::linalg::Chol6;
use super::model::{Mat6, Scaled, Vec6};

/// Most Gauss–Newton iterations of one update.
pub const MAX_ITERATIONS: usize = 8;
/// A sample's term in the likelihood is capped at this multiple of the gate: one shock cannot
/// dictate the tuning, but a stretch the model cannot follow (an impact pulse with too small a
/// `q`) costs far more than its gated samples alone would.
pub const LIKELIHOOD_CAP: f64 = 100.0;
/// Largest `|Ω|` (rad/s) the filter accepts as plausible; beyond it the state is a runaway.
pub const OMEGA_LIMIT: f64 = 1e5;

/// The outcome of one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Outcome {
    /// The update was applied; `cost` is its normalised innovation squared (noise units²).
    Accepted { cost: f64 },
    /// The innovation failed the gate (or the update failed numerically): prediction only.
    Rejected { cost: f64 },
}

/// A filter on one hypothesis.
#[derive(Clone, Debug)]
pub(crate) struct Core {
    pub(crate) sc: Scaled,
    pub(crate) tau: f64,
    /// Jerk density per unit noise variance.
    pub(crate) q: f64,
    pub(crate) x: Vec6,
    pub(crate) p: Mat6,
    pub(crate) t: f64,
    /// Gate on the normalised innovation squared (in units of the noise variance).
    gate: f64,
    /// The noise variance when fixed (1 for known noise levels), else estimated on the run.
    fixed: Option<f64>,
    /// `Σ c` over accepted samples, and their number (the running noise variance).
    sum_cost: f64,
    n_cost: usize,
    /// Likelihood sums: `Σ min(c, gate·λ)`, `Σ log det S̃`, samples counted.
    pub(crate) ll_cost: f64,
    pub(crate) ll_logdet: f64,
    pub(crate) ll_n: usize,
    /// Samples rejected in a row.
    pub(crate) rejected_run: usize,
    /// The last accepted update's correction `x − x̄` (`None` after a rejection or a reset).
    last: Option<Vec6>,
    /// Whether the next update's iterations start at its prediction moved by `last`: when
    /// that correction agreed with the one before to 10 % (smooth motion measured with little
    /// noise: the corrections follow the model's misfit, which changes slowly, and the
    /// iterations start next to the minimum, one fewer of them). Otherwise they start at `x̄`
    /// (noise makes neighbouring corrections independent, and `x̄` is as good a start and
    /// costs nothing).
    carry: bool,
    /// Scratch of the update (kept here so that no large value is moved per sample).
    scratch: Scratch,
}

/// Work space of one update.
#[derive(Clone, Debug)]
struct Scratch {
    xbar: Vec6,
    pbar: Mat6,
    pinv: Mat6,
    lam: Mat6,
    x: Vec6,
    p: Mat6,
    jtj: Mat6,
    chol_pbar: Chol6,
    chol_lam: Chol6,
}

impl Core {
    pub(crate) fn new(
        sc: Scaled,
        tau: f64,
        q: f64,
        fixed: Option<f64>,
        t: f64,
        x: Vec6,
        p: Mat6,
    ) -> Self {
        let m = sc.a.len();
        Self {
            sc,
            tau,
            q,
            x,
            p,
            t,
            gate: gate(m),
            fixed,
            sum_cost: 0.0,
            n_cost: 0,
            ll_cost: 0.0,
            ll_logdet: 0.0,
            ll_n: 0,
            rejected_run: 0,
            last: None,
            carry: false,
            scratch: Scratch {
                xbar: Vec6::zeros(),
                pbar: Mat6::zeros(),
                pinv: Mat6::zeros(),
                lam: Mat6::zeros(),
                x: Vec6::zeros(),
                p: Mat6::zeros(),
                jtj: Mat6::zeros(),
                chol_pbar: Chol6::zero(),
                chol_lam: Chol6::zero(),
            },
        }
    }

    /// The noise variance: the fixed one, else the mean accepted cost per equation (`None`
    /// until 20 samples were accepted).
    pub(crate) fn lambda(&self) -> Option<f64> {
        if let Some(l) = self.fixed {
            Some(l)
        } else if self.n_cost >= 20 {
            Some((self.sum_cost / (self.n_cost * self.sc.a.len()) as f64).max(f64::MIN_POSITIVE))
        } else {
            None
        }
    }

    /// Whether the gate rejects an update of cost `cost` at the noise variance `lambda`.
    #[inline]
    pub(crate) fn gates(&self, cost: f64, lambda: f64) -> bool {
        cost > self.gate * lambda
    }

    /// Fixes the noise variance at `lambda` from here on.
    pub(crate) fn fix_noise(&mut self, lambda: f64) {
        self.fixed = Some(lambda);
    }

    /// The prediction to `t`: `(F x, F P Fᵀ + Q)`.
    #[inline]
    pub(crate) fn predict(&self, t: f64) -> (Vec6, Mat6) {
        predict(&self.x, &self.p, t - self.t, self.tau, self.q)
    }

    /// Whether the state is finite and plausible.
    pub(crate) fn healthy(&self) -> bool {
        all_finite(&self.x, &self.p)
            && Vec3::new(self.x[0], self.x[1], self.x[2]).norm() < OMEGA_LIMIT
    }

    /// Replaces the state at time `t`.
    pub(crate) fn reset(&mut self, t: f64, x: Vec6, p: Mat6) {
        self.t = t;
        self.x = x;
        self.p = p;
        self.rejected_run = 0;
        self.last = None;
    }

    /// Processes the projected sample `z` at time `t`.
    pub(crate) fn step(&mut self, t: f64, z: &[f64]) -> Outcome {
        let dt = t - self.t;
        predict_into(
            &self.x,
            &self.p,
            dt,
            self.tau,
            self.q,
            &mut self.scratch.xbar,
            &mut self.scratch.pbar,
        );
        self.t = t;
        match self.update(z) {
            Some((cost, logdet)) => {
                let lambda = self.lambda();
                let gated = lambda.is_some_and(|l| self.gates(cost, l));
                let cap = lambda.map_or(cost, |l| cost.min(LIKELIHOOD_CAP * self.gate * l));
                self.ll_cost += cap;
                self.ll_logdet += logdet;
                self.ll_n += 1;
                if gated {
                    self.reject();
                    Outcome::Rejected { cost }
                } else {
                    let c = self.scratch.x - self.scratch.xbar;
                    self.carry = self
                        .last
                        .is_some_and(|l| (c - l).norm_squared() <= 0.01 * c.norm_squared());
                    self.last = Some(c);
                    self.x = self.scratch.x;
                    self.p = self.scratch.p;
                    self.sum_cost += cost;
                    self.n_cost += 1;
                    self.rejected_run = 0;
                    Outcome::Accepted { cost }
                }
            }
            None => {
                self.ll_cost += self
                    .lambda()
                    .map_or(0.0, |l| LIKELIHOOD_CAP * self.gate * l);
                self.ll_n += 1;
                self.reject();
                Outcome::Rejected {
                    cost: f64::INFINITY,
                }
            }
        }
    }

    /// After a rejected sample (the state its prediction): the iterated update of the
    /// projected sample `z` from the prediction moved by `shift` with covariance `widen`
    /// added, as `(cost, x, P)`, the state left as it is; `None` when a factorisation fails.
    pub(crate) fn retry(
        &mut self,
        z: &[f64],
        shift: &Vec6,
        widen: &Mat6,
    ) -> Option<(f64, Vec6, Mat6)> {
        self.scratch.xbar = self.x + shift;
        self.scratch.pbar = self.p + widen;
        self.last = None;
        self.update(z)?;
        // The cost evaluated at the end point, not the Gauss–Newton model's running account
        // of it: from a prior moved far, the account can run below zero (clamped to 0) at a
        // point that fits neither the data nor the prior.
        let x = self.scratch.x;
        let cost = self.end_cost(z, &x);
        cost.is_finite().then_some((cost, x, self.scratch.p))
    }

    /// Takes `(x, p)` (from [`Core::retry`]) as the state at the rejected sample: the run of
    /// rejected samples ends there.
    pub(crate) fn follow(&mut self, x: Vec6, p: Mat6) {
        self.x = x;
        self.p = p;
        self.rejected_run = 0;
        self.last = None;
    }

    /// Keeps the prediction.
    fn reject(&mut self) {
        self.last = None;
        self.x = self.scratch.xbar;
        self.p = self.scratch.pbar;
        self.rejected_run += 1;
    }

    /// The iterated update from the prediction in the scratch space into its `x`, `p`;
    /// `None` when a factorisation fails (a numerically broken state). Returns
    /// `(c, log det S̃)`.
    ///
    /// **Leaving rest.** The outputs are even in `Ω` at a given `Ω̇`, so the posterior has a
    /// second mode near `−Ω*` whose data term is the same; only the prior tells them apart.
    /// Where the prediction's `Ω̄` is nearer zero than the estimate's `Ω*` (`|Ω̄| < ½|Ω*|`: the
    /// record leaving rest, or crossing zero), the iteration from the prediction can end in
    /// either mode, depending on the sign of rounding-sized components, so the mode at `−Ω*` is
    /// found too and the one of smaller posterior cost kept. The white-jerk prior correlates
    /// the increments of `Ω` and `Ω̇` (`Ω̇` up by `J` over a step moves `Ω` by about `τJ/2` the
    /// same way), which the mirror breaks: on exact outputs of the paper's motion at 0.1 s
    /// (N = 11, `simgen::random_layout(11, 0.3, 10479)` from rest) the update kept
    /// `Ω_z = −0.005` for `+0.005` where `Ω̇_z` stepped from 0 to 0.1 rad/s².
    #[inline]
    fn update(&mut self, z: &[f64]) -> Option<(f64, f64)> {
        let sc = &mut self.scratch;
        if !sc.chol_pbar.factor(&sc.pbar) {
            return None;
        }
        let logdet_pbar = sc.chol_pbar.log_det();
        sc.chol_pbar.inverse_into(&mut sc.pinv);
        let mut x = sc.xbar;
        // The start: the prediction moved by the last accepted correction when the last two
        // corrections agreed (see `carry`); the minimum and its tolerance are the same from
        // either start.
        if let Some(c) = self.last.filter(|_| self.carry) {
            x += c;
        }
        let (mut x, mut cost) = self.iterate(z, x)?;
        let w = Vec3::new(x[0], x[1], x[2]);
        let wbar = Vec3::new(
            self.scratch.xbar[0],
            self.scratch.xbar[1],
            self.scratch.xbar[2],
        );
        if wbar.norm() < 0.5 * w.norm() {
            let mirror = Vec6::new(-x[0], -x[1], -x[2], x[3], x[4], x[5]);
            let here = self.end_cost(z, &x);
            let kept = self.scratch.chol_lam;
            // The mirror must win by a noise variance (a likelihood ratio of e^½; any margin
            // while the noise is not yet estimated): at rest the two modes are one point to
            // rounding and their costs differ by rounding.
            let margin = self.lambda().unwrap_or(0.0);
            match self.iterate(z, mirror) {
                Some((xm, cm)) if self.end_cost(z, &xm) < here - margin => (x, cost) = (xm, cm),
                _ => self.scratch.chol_lam = kept,
            }
        }
        let sc = &mut self.scratch;
        let logdet_lam = sc.chol_lam.log_det();
        sc.chol_lam.inverse_into(&mut sc.p);
        sc.x = x;
        let cost = cost.max(0.0);
        if !(cost.is_finite() && x.iter().all(|v| v.is_finite())) {
            return None;
        }
        Some((cost, logdet_lam + logdet_pbar))
    }

    /// Gauss–Newton on the posterior cost of `z` from `x` (the prediction and its inverse
    /// covariance in the scratch space): the end point and the model's account of its cost,
    /// with the posterior information at the last iterate factored; `None` when a
    /// factorisation fails.
    #[inline]
    fn iterate(&mut self, z: &[f64], mut x: Vec6) -> Option<(Vec6, f64)> {
        let sc = &mut self.scratch;
        let zz: f64 = z.iter().map(|v| v * v).sum();
        let xbar = sc.xbar;
        let mut jtr = Vec6::zeros();
        let mut cost = 0.0;
        let mut factored = false;
        for _ in 0..MAX_ITERATIONS {
            let rr = self.sc.linearise(z, &x, &mut sc.jtj, &mut jtr);
            let dx = x - xbar;
            let pd = sc.pinv * dx;
            cost = rr + dx.dot(&pd);
            let g = jtr - pd;
            sc.lam = sc.pinv + sc.jtj;
            if !sc.chol_lam.factor(&sc.lam) {
                return None;
            }
            factored = true;
            let step = sc.chol_lam.solve(&g);
            let decrease = g.dot(&step);
            x += step;
            // The Gauss–Newton model's decrease `δᵀΛδ` (the squared step in posterior standard
            // deviations) below 1e-8 of the cost (≈ m noise variances): the step is below 1e-4
            // of a posterior standard deviation. The data term covers exact data, where the
            // cost itself goes to 0 and only rounding of `z` is left.
            cost -= decrease;
            if decrease <= 1e-8 * (cost + decrease) + 1e-28 * zz {
                break;
            }
        }
        factored.then_some((x, cost))
    }

    /// The posterior cost of `z` evaluated at `x` (data and prior terms).
    fn end_cost(&mut self, z: &[f64], x: &Vec6) -> f64 {
        let mut jtr = Vec6::zeros();
        let rr = self.sc.linearise(z, x, &mut self.scratch.jtj, &mut jtr);
        let dx = x - self.scratch.xbar;
        rr + dx.dot(&(self.scratch.pinv * dx))
    }
}

/// The innovation gate on a cost of `m` equations, in units of the noise variance:
/// `m + 10√(2m) + 20` (also the gate of the sample's own fit, module `exact`).
pub(crate) fn gate(m: usize) -> f64 {
    let m = m as f64;
    m + 10.0 * (2.0 * m).sqrt() + 20.0
}

/// Whether every entry of a state and its covariance is finite, by one sum instead of 42 tests:
/// the sum is finite exactly when every term is (a NaN or an infinity of either sign makes it
/// NaN or infinite), unless finite terms overflow it, near 10³⁰⁸, far beyond any sane state.
#[inline]
pub(crate) fn all_finite(x: &Vec6, p: &Mat6) -> bool {
    (x.iter().sum::<f64>() + p.iter().sum::<f64>()).is_finite()
}

/// `F x` and `F P Fᵀ + Q` over an interval `dt` (scaled state of time unit `tau`).
#[inline]
pub(crate) fn predict(x: &Vec6, p: &Mat6, dt: f64, tau: f64, q: f64) -> (Vec6, Mat6) {
    let mut xb = Vec6::zeros();
    let mut pb = Mat6::zeros();
    predict_into(x, p, dt, tau, q, &mut xb, &mut pb);
    (xb, pb)
}

/// [`predict`] into `xb`, `pb` (exactly symmetric).
#[inline]
pub(crate) fn predict_into(
    x: &Vec6,
    p: &Mat6,
    dt: f64,
    tau: f64,
    q: f64,
    xb: &mut Vec6,
    pb: &mut Mat6,
) {
    let u = dt / tau;
    for i in 0..3 {
        xb[i] = x[i] + u * x[i + 3];
        xb[i + 3] = x[i + 3];
    }
    // F P Fᵀ by blocks: [[P11 + u(P12 + P21) + u²P22, P12 + uP22], [P21 + uP22, P22]], from
    // the lower triangle of P (symmetric by construction), written symmetric.
    let q11 = q * dt * dt * dt / 3.0;
    let q12 = q * tau * dt * dt / 2.0;
    let q22 = q * tau * tau * dt;
    let s = |i: usize, j: usize| if i >= j { p[(i, j)] } else { p[(j, i)] };
    // (Constant ranges with the triangular bound as a condition: unrolled, see `linalg`.)
    for i in 0..3 {
        for j in 0..3 {
            if j > i {
                continue;
            }
            let v = s(i, j)
                + u * (s(i, j + 3) + s(i + 3, j))
                + u * u * s(i + 3, j + 3)
                + if i == j { q11 } else { 0.0 };
            pb[(i, j)] = v;
            pb[(j, i)] = v;
        }
    }
    for i in 0..3 {
        for j in 0..3 {
            // Row Ω̇ i, column Ω j: P21 + u P22.
            let v = s(i + 3, j) + u * s(i + 3, j + 3) + if i == j { q12 } else { 0.0 };
            pb[(i + 3, j)] = v;
            pb[(j, i + 3)] = v;
        }
    }
    for i in 0..3 {
        for j in 0..3 {
            if j > i {
                continue;
            }
            let v = s(i + 3, j + 3) + if i == j { q22 } else { 0.0 };
            pb[(i + 3, j + 3)] = v;
            pb[(j + 3, i + 3)] = v;
        }
    }
}
