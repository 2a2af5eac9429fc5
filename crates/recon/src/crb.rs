//! The Cramér–Rao bound of one sample, and the layout diagnostics built on the same matrices.
//!
//! # The bound
//!
//! With independent Gaussian noise of standard deviation `σ_j` on the output `y_j = k_j p_j + b_j`
//! of sensor `j`, the Fisher information of one sample about `x = [σ_L, Ω̇, Ω]` is
//!
//! ```text
//! F = Σ_j (k_j/σ_j)² g_j g_jᵀ,      g_j = [s_jᵀ, c_jᵀ, 2(M_j Ω)ᵀ]ᵀ     (docs/notes.md §4)
//! ```
//!
//! and every unbiased estimator has `cov(x̂) ⪰ F⁻¹`. `F` depends on the rate `Ω` only (not on
//! `σ_L` or `Ω̇`), and the `Ω` rows of `g_j` are linear in `Ω`: the bound on `Ω` scales as
//! `σ/|Ω|`, and it is infinite at `Ω = 0`, where the output is stationary in `Ω` (it is even).
//! [`CrbModel::at`] returns the full 9×9 covariance from the SVD of the weighted Jacobian
//! (`F⁻¹ = V S⁻² Vᵀ`, no explicit inverse of `F`).
//!
//! The `Ω` block alone is the inverse of the Schur complement of `F`, which is the Gauss–Newton
//! normal matrix of the projected residual of [`crate::ml`]: `cov(Ω̂) ⪰ (J_rᵀ J_r)⁻¹` with
//! `J_r = −2[A_ℓ Ω]ᵀ`. [`CrbModel::rate_bound`] uses that cheap route (one 3×3 eigenproblem)
//! and is what a per-sample diagnostics column should call.
//!
//! # Worst direction
//!
//! Because `J_r` is linear in `Ω = ρu`, `cov(Ω̂) ⪰ ρ⁻² (J_r(u)ᵀ J_r(u))⁻¹`: every layout has a
//! direction `u` of `Ω` where the bound is largest. It is unbounded where `J_r(u)` loses rank,
//! i.e. where some `v ≠ 0` has `uᵀA_ℓv = 0` for every `ℓ`: `N − 6` bilinear equations on the
//! four dimensions of `(u, v)` (two unit vectors). For `N = 9` that leaves a curve: the cone
//! `det[A₁u, A₂u, A₃u] = 0`. For `N = 10` it leaves isolated directions, which exist on most
//! random layouts (11 of 12 tested), so even a 10-sensor layout has rates it cannot resolve.
//! From `N = 11` on there are generically none and the worst bound is finite.
//! [`CrbModel::worst_direction`] scans a Fibonacci lattice of the half sphere (the bound is even
//! in `u`) and polishes the worst point by a shrinking pattern search.
//!
//! # Beyond the Cramér–Rao bound
//!
//! The bound is reached by an estimator only where the model is linear over the noise's reach.
//! Here the outputs are quadratic in `Ω`, and on weak samples (small `|Ω|`, a poorly resolved
//! direction) the curvature matters. The second-order Bhattacharyya bound
//! ([`CrbModel::bhattacharyya_rate_mse`]) adds the second derivatives of the density to the
//! scores: with whitened noise `e ~ N(0, I)`, Jacobian rows `g_j` and second derivatives
//! `h_ab` of the whitened outputs (non-zero for the `Ω`–`Ω` pairs only, `2 M_j[a, b]/σ_j`),
//!
//! ```text
//! v_a  = gᵀ_a e                              (the scores, covariance F)
//! w_ab = (∂²p/∂x_a∂x_b)/p = eᵀh_ab − F_ab + v_a v_b
//! E[v w_ab] = C = gᵀh_ab,   E[w_ab w_cd] = D = h_abᵀh_cd + F_ac F_bd + F_ad F_bc
//! cov(x̂) ⪰ (F − C D⁻¹ Cᵀ)⁻¹ ⪰ F⁻¹
//! ```
//!
//! for every estimator whose bias and its first two derivatives vanish at the truth. The
//! excess over `F⁻¹` is of relative order `σ²` (quartering `σ` divides it by 16). It tells whether a ratio of
//! an estimator to the Cramér–Rao bound above 1 is the problem's or the estimator's: where
//! this bound is near the Cramér–Rao bound and the estimator is not, another unbiased
//! estimator could do better.
//!
//! # Second order of the maximum likelihood
//!
//! Which estimator reaches what, beyond the Cramér–Rao bound, follows from the perturbation
//! expansion of the per-sample maximum likelihood ([`crate::ml`]). Eliminating `σ_L` and `Ω̇`
//! leaves `z = f(Ω) + ε` with `f_ℓ(Ω) = ΩᵀA_ℓΩ` (`ℓ = 1 … m = N − 6`) and `ε ~ N(0, σ²I)`
//! (the projection whitens the noise; `σ` the largest noise level), and the ML of `Ω` is the
//! least-squares fit of it. `f` is quadratic: with `J = ∂f/∂Ω` (rows `2(A_ℓΩ)ᵀ`) and
//! `H_ℓ = 2A_ℓ`, exactly `f(Ω + δ) = f(Ω) + Jδ + ½H[δ, δ]` and `J(Ω + δ) = J + H[δ]`, where
//! `H[x, y]` is the vector `[xᵀH_ℓy]`, `H[x]` the matrix of rows `(H_ℓx)ᵀ` and
//! `H(v) = Σ_ℓ v_ℓ H_ℓ`, so that `H[x]ᵀv = H(v)x`. The error `δ = Ω̂ − Ω` solves the normal
//! equations `(J + H[δ])ᵀ(ε − Jδ − ½H[δ, δ]) = 0`. With `δ = a₁ + a₂ + a₃ + …`, `a_k` of
//! order `σᵏ`, `N = JᵀJ` and the residual `u = (I − JN⁻¹Jᵀ)ε` (independent of `a₁`), the
//! orders one to three give
//!
//! ```text
//! a₁ = N⁻¹Jᵀε
//! N a₂ = H(u) a₁ − ½ JᵀH[a₁, a₁]
//! N a₃ = H(u) a₂ − JᵀH[a₁, a₂] − H(J a₂ + ½H[a₁, a₁]) a₁
//! ```
//!
//! and, the odd moments of `ε` vanishing, `E δδᵀ = σ²N⁻¹ + E a₂a₂ᵀ + E(a₁a₃ᵀ + a₃a₁ᵀ) + O(σ⁶)`
//! (Clarke 1980 treats the general non-linear regression this way; the terms of its third
//! derivatives vanish here). The moments are simplest in normalised coordinates: with the SVD
//! `J = U₁SVᵀ`, `U = [U₁ U₂]` square, put `δ = VS⁻¹δ'`, so that `J' = U₁` and `N' = I`, and
//! split the second derivatives `H'_ℓ = S⁻¹VᵀH_ℓVS⁻¹` along the tangent and the normal space
//! of the surface `f`:
//!
//! ```text
//! Γ_a = Σ_ℓ (U₁)_ℓa H'_ℓ   (a = 1…3, tangential: the parametrisation's curvature)
//! Ñ_r = Σ_ℓ (U₂)_ℓr H'_ℓ   (r = 1…m−3, normal: the surface's own curvature)
//! γ_a = tr Γ_a,   ν_r = tr Ñ_r,   R = Σ_r Ñ_r²,   S_ab = tr(Γ_a Γ_b)
//! ```
//!
//! Then `a₁' = U₁ᵀε` and `U₂ᵀε` are independent `N(0, σ²I)`, and Isserlis' theorem gives,
//! per `σ⁴` (per `σ²` for the bias):
//!
//! ```text
//! b'       = E a₂'                = −½ γ
//! E a₂'a₂'ᵀ                       = R + ¼ γγᵀ + ½ S
//! X_ab     = (E a₃'a₁'ᵀ)_ab       = Σ_ij Γ_a,ij Γ_j,ib + ½ Σ_j γ_j Γ_a,bj − ½ Σ_r ν_r Ñ_r,ab
//! ```
//!
//! (in `E a₃'a₁'ᵀ` the term `H(u)N⁻¹H(u)a₁` contributes `+R` and the term
//! `−½H(H[a₁, a₁])a₁` contains `−R`: they cancel). Differentiating the bias
//! `b(Ω) = −½σ²N⁻¹Jᵀ[tr(H_ℓN⁻¹)]` along `Ω` gives `∂b/∂Ω = X` in the same units: the cross
//! moment is the bias's Jacobian times the covariance, `E a₃a₁ᵀ = (∂b/∂Ω) σ²N⁻¹`. Hence, per
//! `σ⁴` in normalised units,
//!
//! ```text
//! ML:                  E δ'δ'ᵀ − I = R + ¼ γγᵀ + ½ S + X + Xᵀ
//! bias-corrected ML:   cov − I     = R + ½ S           (Ω̃ = Ω̂ − b(Ω̂))
//! ```
//!
//! since `Ω̃ − Ω = a₁ + (a₂ − b) + (a₃ − (∂b/∂Ω)a₁) + O(σ⁴)` and the last bracket is
//! uncorrelated with `a₁`. Back in `Ω` each matrix `M'` is `VS⁻¹M'S⁻¹Vᵀ`; as `J` is linear in
//! `Ω`, the excess over the bound is of relative order `σ²/|Ω|⁴`. The corrected form is the
//! classical one for curved exponential families (Efron 1975, Amari 1982; one sample at noise
//! `σ` is `n` samples at `σ√n`): `½S` is the connection term of the parametrisation and `R`
//! the statistical (Efron) curvature of the surface, both the same for every estimator that
//! is efficient to first order and unbiased to second; any other such estimator adds a third,
//! non-negative term (the curvature of its ancillary family), which vanishes for the maximum
//! likelihood (in Amari's count of orders, the bias-corrected ML is third-order efficient). So
//! no per-sample estimator efficient to first order and unbiased to second does better than
//! `σ²N⁻¹ + σ⁴VS⁻¹(R + ½S)S⁻¹Vᵀ` to this order. The second-order Bhattacharyya bound recovers
//! the `½S` term only (for the three-parameter model of `z`, `C K⁻¹ Cᵀ = ½S` in these units;
//! the nine-parameter bound of [`CrbModel::bhattacharyya_rate_mse`] equals the corrected ML at
//! `N = 9`, where `m = 3` leaves no normal space and `R = 0`, in the tests): the gap between it
//! and the bias-corrected ML is `R`, which no such estimator closes.
//! [`CrbModel::second_order_rate`] returns all three.
//!
//! # Example
//! ```
//! use kinematics::Vec3;
//! let layout = simgen::random_layout(12, 0.3, 7);
//! let bound = recon::crb::crb(&layout, &Vec3::new(1.0, -2.0, 3.0), &[0.01; 12]).unwrap();
//! // The 1-σ bound on each component of Ω, rad/s, and its sum of squares.
//! assert!(bound.ang_rate.iter().all(|s| *s > 0.0 && s.is_finite()));
//! let mse = bound.rate_mse();
//! assert!((mse - bound.ang_rate.norm_squared()).abs() <= 1e-12 * mse);
//! ```

use kinematics::{Layout, Mat3, Vec3};
use nalgebra::{DMatrix, SMatrix, SymmetricEigen};

use crate::error::ReconError;
use crate::linalg::svd;
use crate::projection::Projection;
use crate::solver::check_noise;

/// The Cramér–Rao bound of one sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Crb {
    /// The 9×9 lower bound `F⁻¹` on the covariance of `[σ_L, Ω̇, Ω]` (order of
    /// [`kinematics::Motion::to_array`]).
    pub covariance: SMatrix<f64, 9, 9>,
    /// 1-σ bound per axis of `σ_L`, m/s².
    pub accel: Vec3,
    /// 1-σ bound per axis of `Ω̇`, rad/s².
    pub ang_accel: Vec3,
    /// 1-σ bound per axis of `Ω`, rad/s.
    pub ang_rate: Vec3,
}

impl Crb {
    /// The bound on the mean squared error `E|Ω̂ − Ω|²` (trace of the `Ω` block), (rad/s)².
    pub fn rate_mse(&self) -> f64 {
        (6..9).map(|i| self.covariance[(i, i)]).sum()
    }
}

/// The second-order moments of the per-sample maximum-likelihood estimate of `Ω` at one
/// sample, from [`CrbModel::second_order_rate`] (module doc, "Second order of the maximum
/// likelihood"). Matrices in (rad/s)², the bias in rad/s.
#[derive(Clone, Debug, PartialEq)]
pub struct SecondOrder {
    /// The Cramér–Rao bound on the `Ω` block, `σ²(JᵀJ)⁻¹` (order `σ²`).
    pub crb: Mat3,
    /// The bias `E Ω̂ − Ω` of the maximum likelihood to order `σ²`.
    pub bias: Vec3,
    /// `E (Ω̂ − Ω)(Ω̂ − Ω)ᵀ` of the maximum likelihood to order `σ⁴`.
    pub ml: Mat3,
    /// The covariance of the bias-corrected `Ω̂ − b(Ω̂)` to order `σ⁴` (its bias is of order
    /// `σ⁴`, so this is its mean squared error to that order too).
    pub corrected: Mat3,
}

impl SecondOrder {
    /// The Cramér–Rao bound on `E|Ω̂ − Ω|²` (equals [`Crb::rate_mse`]), (rad/s)².
    pub fn crb_mse(&self) -> f64 {
        self.crb.trace()
    }

    /// `E|Ω̂ − Ω|²` of the maximum likelihood to order `σ⁴`, (rad/s)².
    pub fn ml_mse(&self) -> f64 {
        self.ml.trace()
    }

    /// `E|Ω̃ − Ω|²` of the bias-corrected maximum likelihood to order `σ⁴`, (rad/s)².
    pub fn corrected_mse(&self) -> f64 {
        self.corrected.trace()
    }
}

/// The direction of `Ω` where a layout resolves the rate worst.
#[derive(Clone, Debug, PartialEq)]
pub struct WorstDirection {
    /// Unit direction `u` (sign arbitrary: the bound is even in `u`).
    pub direction: Vec3,
    /// Largest 1-σ bound (rad/s) on `Ω` over its axes, at `Ω = u · 1 rad/s`; divide by `|Ω|`
    /// for another magnitude. Infinite when [`WorstDirection::singular`].
    pub rate_sigma_at_unit_rate: f64,
    /// Whether the reduced Jacobian loses rank there (numerically): the bound is unbounded.
    pub singular: bool,
}

/// A layout and its noise levels, set up once for many Cramér–Rao evaluations.
#[derive(Clone, Debug)]
pub struct CrbModel {
    /// Weighted rows `(k_j σ_ref/σ_j) [s_jᵀ, c_jᵀ]` and `(k_j σ_ref/σ_j) M_j`.
    rows: Vec<([f64; 6], Mat3)>,
    /// The projection with the noise levels `σ_j/σ_ref`.
    projection: Projection,
    /// The largest noise level: every bound is computed for `σ_j/σ_ref` and scaled by it.
    sigma_ref: f64,
}

impl CrbModel {
    /// Sets up the bound for `layout` with per-sensor noise `sigma` (m/s², layout order).
    ///
    /// Needs `N ≥ 9` (below that `Ω` is never identifiable from one sample) and `H` of rank 6.
    /// The bound is linear in a common factor of the noise levels and in `1/|Ω|` for the `Ω`
    /// block, so it is computed for `σ_j/max σ` and a unit rate and scaled afterwards: noise
    /// levels or rates near the ends of the f64 range give bounds, not overflows.
    pub fn new(layout: &Layout, sigma: &[f64]) -> Result<Self, ReconError> {
        check_noise(layout, sigma)?;
        if layout.len() < 9 {
            return Err(ReconError::TooFewSensors {
                solver: "Cramér–Rao bound".into(),
                need: 9,
                have: layout.len(),
            });
        }
        let sigma_ref = sigma.iter().copied().fold(0.0, f64::max);
        let rel: Vec<f64> = sigma.iter().map(|s| s / sigma_ref).collect();
        let projection = Projection::new(layout, Some(&rel))?;
        let rows = layout
            .sensors()
            .iter()
            .zip(&rel)
            .map(|(s, sig)| {
                let w = s.scale().abs() / sig;
                let (d, c) = (s.direction() * w, s.lever() * w);
                ([d.x, d.y, d.z, c.x, c.y, c.z], s.quadratic_form() * w)
            })
            .collect();
        Ok(Self {
            rows,
            projection,
            sigma_ref,
        })
    }

    /// The same noise level `sigma` (m/s²) on every sensor.
    pub fn uniform(layout: &Layout, sigma: f64) -> Result<Self, ReconError> {
        Self::new(layout, &vec![sigma; layout.len()])
    }

    /// The full bound at rate `rate` (rad/s). A singular Fisher matrix (`Ω = 0`, or `Ω` on a
    /// singular direction of a 9-sensor layout) is refused with [`ReconError::RankDeficient`].
    /// The per-axis 1-σ values are always representable when the bound is; the covariance
    /// entries (squares) may under- or overflow at extreme scales.
    pub fn at(&self, rate: &Vec3) -> Result<Crb, ReconError> {
        if !rate.iter().all(|v| v.is_finite()) {
            return Err(ReconError::NonFinite {
                what: "the angular rate".into(),
            });
        }
        // J(Ω) = J(u)·D with u = Ω/ρ, D = diag(1 ×6, ρ ×3): cov = σ_ref² D⁻¹ cov(u) D⁻¹.
        let rho = safe_norm(rate);
        let u = if rho > 0.0 { rate / rho } else { *rate };
        let n = self.rows.len();
        let mut j = DMatrix::zeros(n, 9);
        for (r, (hc, m)) in self.rows.iter().enumerate() {
            let g = m * u * 2.0;
            for k in 0..6 {
                j[(r, k)] = hc[k];
            }
            for k in 0..3 {
                j[(r, 6 + k)] = g[k];
            }
        }
        let f = svd(&j, "the weighted Jacobian of the outputs")?;
        let rank = f.rank();
        if rank < 9 {
            return Err(ReconError::RankDeficient {
                matrix: "Fisher information at this rate".into(),
                rank,
                need: 9,
                reason: "the rate is not identifiable to first order here (Ω = 0, or Ω on a \
                         singular direction of the layout)"
                    .into(),
            });
        }
        let mut cov_u = SMatrix::<f64, 9, 9>::zeros();
        for (k, sk) in f.s.iter().enumerate() {
            let vk = SMatrix::<f64, 9, 1>::from_fn(|i, _| f.v[(i, k)]);
            cov_u += vk * vk.transpose() / (sk * sk);
        }
        let d = |i: usize| if i < 6 { 1.0 } else { rho };
        let cov = SMatrix::<f64, 9, 9>::from_fn(|a, b| {
            (self.sigma_ref / d(a)) * (self.sigma_ref / d(b)) * cov_u[(a, b)]
        });
        let sd = |i: usize| cov_u[(i, i)].sqrt() * self.sigma_ref / d(i);
        Ok(Crb {
            covariance: cov,
            accel: Vec3::new(sd(0), sd(1), sd(2)),
            ang_accel: Vec3::new(sd(3), sd(4), sd(5)),
            ang_rate: Vec3::new(sd(6), sd(7), sd(8)),
        })
    }

    /// `√(E|Ω̂ − Ω|²)` bound at `rate` (rad/s): the root of the trace of the `Ω` block, by the
    /// cheap Schur-complement route; infinite where the bound is unbounded (or `rate` is not
    /// finite). This is the number for a per-sample diagnostics column.
    pub fn rate_bound(&self, rate: &Vec3) -> f64 {
        let rho = safe_norm(rate);
        if !(rho.is_finite() && rho > 0.0) {
            return f64::INFINITY;
        }
        let n = self.projection.normal_matrix(&(rate / rho));
        if !n.iter().all(|v| v.is_finite()) {
            return f64::INFINITY;
        }
        let eig = SymmetricEigen::new(n);
        let lmax = eig.eigenvalues.max();
        let tr: f64 = eig
            .eigenvalues
            .iter()
            .map(|l| {
                if *l > 1e-14 * lmax {
                    1.0 / l
                } else {
                    f64::INFINITY
                }
            })
            .sum();
        tr.sqrt() * self.sigma_ref / rho
    }

    /// The second-order Bhattacharyya bound on `E|Ω̂ − Ω|²` at `rate` (rad/s), (rad/s)²: a
    /// bound for every estimator unbiased near the truth that is at least the Cramér–Rao bound
    /// ([`Crb::rate_mse`]) and tighter where the model's curvature in `Ω` matters (weak
    /// samples; see the module doc, "Beyond the Cramér–Rao bound"). Infinite where the Fisher
    /// matrix is singular, as the Cramér–Rao bound is; where the computation leaves double
    /// precision (the Fisher matrix's condition near 1e15 in equilibrated units) the
    /// Cramér–Rao bound itself, which is still a bound.
    pub fn bhattacharyya_rate_mse(&self, rate: &Vec3) -> f64 {
        let Some(b) = self.bhattacharyya_blocks(rate) else {
            return f64::INFINITY;
        };
        match b.rate_mse() {
            Some(v) => v,
            // Beyond double precision (F's condition near 1e15 in equilibrated units): the
            // Cramér–Rao bound, which the Bhattacharyya bound always exceeds, is still a bound.
            None => self.at(rate).map_or(f64::INFINITY, |c| c.rate_mse()),
        }
    }

    /// The blocks of the second-order Bhattacharyya matrix at `rate`, in equilibrated
    /// parameters; `None` where a parameter has no information (or a value is not finite).
    fn bhattacharyya_blocks(&self, rate: &Vec3) -> Option<Bhattacharyya> {
        if !rate.iter().all(|v| v.is_finite()) {
            return None;
        }
        // Whitened Jacobian rows g_j (true units) and the Ω–Ω second derivatives 2 M_j / σ_ref.
        let n = self.rows.len();
        let s = self.sigma_ref;
        let mut g = DMatrix::zeros(n, 9);
        for (r, (hc, m)) in self.rows.iter().enumerate() {
            let gw = m * rate * 2.0;
            for k in 0..6 {
                g[(r, k)] = hc[k] / s;
            }
            for k in 0..3 {
                g[(r, 6 + k)] = gw[k] / s;
            }
        }
        // Equilibrate: x̃_k = d_k x_k with d_k = √F_kk. The bound is covariant under a linear
        // change of parameters (the span of the scores and their second derivatives does not
        // change), so it is computed for x̃ and scaled back.
        let scale: Vec<f64> = (0..9).map(|k| g.column(k).norm()).collect();
        if scale.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return None;
        }
        for (k, dk) in scale.iter().enumerate() {
            g.column_mut(k).iter_mut().for_each(|v| *v /= dk);
        }
        let f = g.transpose() * &g;
        // h_ab(j) = ∂²(whitened output j)/∂x̃_a∂x̃_b, non-zero for the Ω–Ω pairs only.
        let mut h = DMatrix::zeros(n, PAIRS.len());
        for (p, &(a, b)) in PAIRS.iter().enumerate() {
            if a >= 6 {
                for (r, (_, m)) in self.rows.iter().enumerate() {
                    h[(r, p)] = 2.0 * m[(a - 6, b - 6)] / (s * scale[a] * scale[b]);
                }
            }
        }
        Some(Bhattacharyya { g, h, f, scale })
    }

    /// The second-order moments of the per-sample maximum-likelihood estimate of `Ω` at the
    /// true rate `rate` (rad/s): its bias to order `σ²`, its mean squared error to order `σ⁴`
    /// and the covariance to order `σ⁴` of the bias-corrected estimate `Ω̂ − b(Ω̂)`, the least
    /// among estimators efficient to first order and unbiased to second (module doc, "Second
    /// order of the maximum likelihood"). The expansion holds where the excess it gives is
    /// small against the bound: on weak samples (an excess of tens of per cent and more) it is
    /// no prediction. Refused with [`ReconError::RankDeficient`] where the Cramér–Rao bound is
    /// unbounded (`Ω = 0`, a singular direction), [`ReconError::NonFinite`] for a rate that is
    /// not finite and [`ReconError::Numerical`] where a moment leaves the f64 range.
    pub fn second_order_rate(&self, rate: &Vec3) -> Result<SecondOrder, ReconError> {
        if !rate.iter().all(|v| v.is_finite()) {
            return Err(ReconError::NonFinite {
                what: "the angular rate".into(),
            });
        }
        let singular = |rank| ReconError::RankDeficient {
            matrix: "Fisher information of Ω at this rate".into(),
            rank,
            need: 3,
            reason: "the rate is not identifiable to first order here (Ω = 0, or Ω on a \
                     singular direction of the layout)"
                .into(),
        };
        let rho = safe_norm(rate);
        if rho == 0.0 {
            return Err(singular(0));
        }
        // Everything at the unit rate u and unit noise, scaled at the end (J(ρu) = ρ J(u)).
        let u = rate / rho;
        let forms = self.projection.forms();
        let m = forms.len();
        let mut j = DMatrix::zeros(m, 3);
        for (l, a) in forms.iter().enumerate() {
            let au = a * u * 2.0;
            for k in 0..3 {
                j[(l, k)] = au[k];
            }
        }
        let f = svd(&j, "the Jacobian of the projected equations")?;
        let rank = f.rank();
        if rank < 3 {
            return Err(singular(rank));
        }
        // Normalised coordinates δ = T δ', T = V S⁻¹: the Jacobian becomes U₁, orthonormal.
        let t = Mat3::from_fn(|i, k| f.v[(i, k)] / f.s[k]);
        let hp: Vec<Mat3> = forms.iter().map(|a| t.transpose() * a * t * 2.0).collect();
        let along = |c: usize| {
            hp.iter()
                .enumerate()
                .fold(Mat3::zeros(), |acc, (l, h)| acc + h * f.u[(l, c)])
        };
        // Tangential (Γ_a) and normal (Ñ_r) parts of the second derivatives.
        let gam = [along(0), along(1), along(2)];
        let normal: Vec<Mat3> = (3..m).map(along).collect();
        let g = Vec3::new(gam[0].trace(), gam[1].trace(), gam[2].trace());
        let r = normal.iter().fold(Mat3::zeros(), |acc, n| acc + n * n);
        let nu = normal
            .iter()
            .fold(Mat3::zeros(), |acc, n| acc + n * n.trace());
        let s = Mat3::from_fn(|a, b| gam[a].component_mul(&gam[b]).sum());
        // X = E a₃a₁ᵀ (= the bias's Jacobian in these coordinates).
        let x = Mat3::from_fn(|a, b| {
            let mut v = -0.5 * nu[(a, b)];
            for i in 0..3 {
                v += 0.5 * g[i] * gam[a][(b, i)];
                for k in 0..3 {
                    v += gam[a][(i, k)] * gam[k][(i, b)];
                }
            }
            v
        });
        let corrected = r + s * 0.5;
        let second = corrected + g * g.transpose() * 0.25;
        let ml = second + x + x.transpose();
        // Back to Ω: first order (σ/ρ)² T Tᵀ, second order (σ/ρ)² (σ/ρ²)² T M' Tᵀ, bias
        // (σ/ρ)²/ρ · T b'.
        let k1 = (self.sigma_ref / rho).powi(2);
        let k2 = k1 * (self.sigma_ref / rho / rho).powi(2);
        let tt = t * t.transpose();
        let out = SecondOrder {
            crb: tt * k1,
            bias: t * g * (-0.5 * k1 / rho),
            ml: tt * k1 + t * ml * t.transpose() * k2,
            corrected: tt * k1 + t * corrected * t.transpose() * k2,
        };
        let finite = |m: &Mat3| m.iter().all(|v| v.is_finite());
        if !(finite(&out.crb)
            && finite(&out.ml)
            && finite(&out.corrected)
            && out.bias.iter().all(|v| v.is_finite()))
        {
            return Err(ReconError::Numerical {
                what: "the second-order moments of the rate".into(),
                reason: "a moment overflowed (a rate or noise level out of range)".into(),
            });
        }
        Ok(out)
    }

    /// The direction of `Ω` where the bound is largest (see the module doc).
    pub fn worst_direction(&self) -> WorstDirection {
        // Smallest eigenvalue of J_r(u)ᵀJ_r(u): the inverse of the largest variance at |Ω| = 1.
        let lmin = |u: &Vec3| {
            SymmetricEigen::new(self.projection.normal_matrix(u))
                .eigenvalues
                .min()
        };
        const POINTS: usize = 2000;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let mut scan: Vec<(f64, Vec3)> = (0..POINTS)
            .map(|i| {
                // Half sphere z ≥ 0 (the bound is even in u).
                let z = (i as f64 + 0.5) / POINTS as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                let u = Vec3::new(r * phi.cos(), r * phi.sin(), z);
                (lmin(&u), u)
            })
            .collect();
        scan.sort_by(|a, b| a.0.total_cmp(&b.0));
        let typical = scan[POINTS / 2].0;
        let (mut best, mut u) = scan[0];
        // Lattice spacing is about √(2π/POINTS) ≈ 0.056 rad; shrink a pattern search from there.
        let mut step = 0.06;
        while step > 1e-9 {
            let (e1, e2) = tangent_basis(&u);
            let mut improved = false;
            for (a, b) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                let cand = (u + (e1 * a + e2 * b) * step).normalize();
                let l = lmin(&cand);
                if l < best {
                    best = l;
                    u = cand;
                    improved = true;
                }
            }
            if !improved {
                step *= 0.5;
            }
        }
        // Relative to the typical direction, a smallest eigenvalue this far down is rounding
        // error of a rank-deficient J_r (eigenvalues carry ~ε·λ_max absolute error).
        let singular = best <= 1e-12 * typical.max(f64::MIN_POSITIVE);
        WorstDirection {
            direction: u,
            rate_sigma_at_unit_rate: if singular {
                f64::INFINITY
            } else {
                self.sigma_ref / best.sqrt()
            },
            singular,
        }
    }
}

/// The pairs `a ≤ b` of the nine parameters, in the order of the Bhattacharyya blocks.
const PAIRS: [(usize, usize); 45] = {
    let mut out = [(0, 0); 45];
    let (mut a, mut k) = (0, 0);
    while a < 9 {
        let mut b = a;
        while b < 9 {
            out[k] = (a, b);
            k += 1;
            b += 1;
        }
        a += 1;
    }
    out
};

/// The second-order Bhattacharyya matrix `[[F, C], [Cᵀ, D]]` of one sample: the covariance of
/// the scores `v_a = ∂ log p/∂x_a` and of `w_ab = (∂²p/∂x_a∂x_b)/p` (pairs [`PAIRS`]), for the
/// parameters `x̃_a = scale_a x_a`. With whitened noise `e ~ N(0, I)`, `v = gᵀe` and
/// `w_ab = eᵀh_ab − F_ab + v_a v_b`, so `F = gᵀg`, `C = gᵀh` (the third moments vanish) and
/// `D = hᵀh + K`, `K` the covariance of the quadratic parts `v_a v_b − F_ab` (Isserlis).
struct Bhattacharyya {
    /// Whitened Jacobian of the outputs (one row a sensor).
    g: DMatrix<f64>,
    /// Whitened second derivatives of the outputs, one column a pair.
    h: DMatrix<f64>,
    /// `gᵀg`.
    f: DMatrix<f64>,
    scale: Vec<f64>,
}

impl Bhattacharyya {
    /// `K_(ab),(cd) = F_ac F_bd + F_ad F_bc`.
    #[cfg(test)]
    fn quadratic_part(&self) -> DMatrix<f64> {
        let f = &self.f;
        DMatrix::from_fn(PAIRS.len(), PAIRS.len(), |p, q| {
            let ((a, b), (c, d)) = (PAIRS[p], PAIRS[q]);
            f[(a, c)] * f[(b, d)] + f[(a, d)] * f[(b, c)]
        })
    }

    /// A square root `B` of `K` (`K = B Bᵀ`) from a Cholesky factor `L` of `F`: with
    /// `v = L u`, `u ~ N(0, I)`, `v_a v_b − F_ab = Σ_i L_ai L_bi (u_i² − 1) + Σ_{i<j} (L_ai L_bj
    /// + L_aj L_bi) u_i u_j`, terms uncorrelated of variances 2 and 1. Its condition number is
    /// `F`'s, where forming `K` and factoring it would square it.
    fn quadratic_root(&self) -> Option<DMatrix<f64>> {
        let l = self.f.clone().cholesky()?.l();
        Some(DMatrix::from_fn(PAIRS.len(), PAIRS.len(), |p, q| {
            let ((a, b), (i, j)) = (PAIRS[p], PAIRS[q]);
            if i == j {
                std::f64::consts::SQRT_2 * l[(a, i)] * l[(b, i)]
            } else {
                l[(a, i)] * l[(b, j)] + l[(a, j)] * l[(b, i)]
            }
        }))
    }

    /// The bound on `E|Ω̂ − Ω|²`; `None` where a factorisation fails in double precision.
    ///
    /// `S = F − C D⁻¹ Cᵀ` with `C = gᵀh`, `D = hᵀh + K` is, by Woodbury, `gᵀ(I + h K⁻¹ hᵀ)⁻¹ g`:
    /// with `K = B Bᵀ`, `W = h B⁻ᵀ` and `I + WWᵀ = RRᵀ`, `S = (R⁻¹g)ᵀ(R⁻¹g)`. A Gram matrix, so
    /// no cancellation: the direct difference loses every digit on weak samples, where
    /// `C D⁻¹ Cᵀ` is nearly `F`.
    fn rate_mse(&self) -> Option<f64> {
        let root = self.quadratic_root()?.lu();
        let w = root.solve(&self.h.transpose())?.transpose();
        let n = self.g.nrows();
        let a = DMatrix::<f64>::identity(n, n) + &w * w.transpose();
        let y = a.cholesky()?.l().solve_lower_triangular(&self.g)?;
        let eig = SymmetricEigen::new(y.transpose() * &y);
        let lmax = eig.eigenvalues.max();
        if !(lmax.is_finite() && lmax > 0.0) {
            return None;
        }
        let mut tr = 0.0;
        for (k, l) in eig.eigenvalues.iter().enumerate() {
            let w: f64 = (6..9)
                .map(|i| (eig.eigenvectors[(i, k)] / self.scale[i]).powi(2))
                .sum();
            if w == 0.0 {
                continue;
            }
            if *l <= 1e-15 * lmax {
                return None;
            }
            tr += w / l;
        }
        tr.is_finite().then_some(tr)
    }

    /// `C = gᵀh` and `D = hᵀh + K`, the blocks the bound eliminates.
    #[cfg(test)]
    fn moments(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        (
            self.g.transpose() * &self.h,
            self.h.transpose() * &self.h + self.quadratic_part(),
        )
    }
}

/// `|v|` without overflow or underflow of the squares (components near 1e±300).
fn safe_norm(v: &Vec3) -> f64 {
    let m = v.amax();
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    m * (v / m).norm()
}

/// Two unit vectors completing `u` to an orthonormal basis.
fn tangent_basis(u: &Vec3) -> (Vec3, Vec3) {
    let a = if u.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    let e1 = u.cross(&a).normalize();
    (e1, u.cross(&e1))
}

/// The Cramér–Rao bound of one sample of `layout` at rate `rate` (rad/s), with per-sensor noise
/// `sigma` (m/s², layout order). See [`CrbModel`] to evaluate many samples.
pub fn crb(layout: &Layout, rate: &Vec3, sigma: &[f64]) -> Result<Crb, ReconError> {
    CrbModel::new(layout, sigma)?.at(rate)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ml::{RefineOptions, refine};
    use kinematics::Motion;
    use nalgebra::{DVector, Matrix3xX};
    use proptest::prelude::*;
    use simgen::{SensorNoise, sensor_outputs};

    /// The Fisher matrix from a central-difference Jacobian of the instrument outputs.
    fn fd_fisher(layout: &Layout, m: &Motion, sigma: &[f64]) -> DMatrix<f64> {
        let x = m.to_array();
        let n = layout.len();
        let mut j = DMatrix::zeros(n, 9);
        for k in 0..9 {
            let h = 1e-6 * (1.0 + x[k].abs());
            let (mut xp, mut xm) = (x, x);
            xp[k] += h;
            xm[k] -= h;
            let (yp, ym) = (
                layout.outputs(&Motion::from_array(&xp)),
                layout.outputs(&Motion::from_array(&xm)),
            );
            for r in 0..n {
                j[(r, k)] = (yp[r] - ym[r]) / (2.0 * h) / sigma[r];
            }
        }
        j.transpose() * j
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]

        /// The bound equals the inverse of a Fisher matrix built from a finite-difference
        /// Jacobian (instrument scale factors included), and its Ω block equals the cheap
        /// Schur-complement route of `rate_bound`.
        #[test]
        fn bound_matches_finite_difference_fisher(
            (layout, m, sigma) in (9usize..=16).prop_flat_map(|n| (
                testkit::layout(n, 0.3),
                testkit::motion(10.0, 20.0, 5.0),
                proptest::collection::vec(0.005..0.05f64, n),
            )),
            scale in 0.9..1.1f64,
        ) {
            prop_assume!(m.ang_rate.norm() > 1.0);
            let layout = Layout::new(layout.sensors().iter().map(|s| s.with_instrument(0.2, scale).unwrap()).collect()).unwrap();
            let Ok(model) = CrbModel::new(&layout, &sigma) else {
                return Err(TestCaseError::reject("ill-conditioned H"));
            };
            let b = match model.at(&m.ang_rate) {
                Ok(b) => b,
                Err(ReconError::RankDeficient { .. }) => return Err(TestCaseError::reject("singular rate")),
                Err(e) => return Err(TestCaseError::fail(e.to_string())),
            };
            let f = fd_fisher(&layout, &m, &sigma);
            // The outputs are quadratic: central differences are exact up to rounding
            // (~ε·|y|/h ≈ 1e-9 relative), so F·cov = I to ~cond(F)·1e-9.
            let prod = &f * DMatrix::from_fn(9, 9, |i, j| b.covariance[(i, j)]);
            let cond = crate::linalg::conditioning(&f, "f").unwrap().condition;
            prop_assume!(cond < 1e6);
            let err = (prod - DMatrix::<f64>::identity(9, 9)).norm();
            prop_assert!(err <= 1e-8 * cond, "‖F·cov − I‖ = {err}, cond {cond}");
            let rb = model.rate_bound(&m.ang_rate);
            prop_assert!((rb * rb - b.rate_mse()).abs() <= 1e-8 * b.rate_mse(), "{} vs {}", rb * rb, b.rate_mse());
        }
    }

    /// Monte Carlo: ML estimates from the truth on noisy samples have the bound's covariance
    /// (the model is nearly linear at this noise level, so ML is efficient).
    #[test]
    fn monte_carlo_covariance_matches_bound() {
        let layout = simgen::random_layout(12, 0.3, 21);
        let m = Motion::new(
            Vec3::new(1.0, 2.0, 9.8),
            Vec3::new(5.0, -3.0, 2.0),
            Vec3::new(2.0, -3.0, 4.0),
        );
        let sigma = 0.01;
        let model = CrbModel::uniform(&layout, sigma).unwrap();
        let bound = model.at(&m.ang_rate).unwrap();
        let proj = Projection::new(&layout, None).unwrap();
        const TRIALS: usize = 4000;
        let ys = sensor_outputs(
            &layout,
            &vec![m; TRIALS],
            SensorNoise::Gaussian { sigma },
            5,
        );
        let mut sum = SMatrix::<f64, 9, 9>::zeros();
        for y in &ys {
            let r = refine(&proj, y, m.ang_rate, &RefineOptions::default()).unwrap();
            let d = SMatrix::<f64, 9, 1>::from_fn(|i, _| r.motion.to_array()[i] - m.to_array()[i]);
            sum += d * d.transpose();
        }
        let cov = sum / TRIALS as f64;
        // A sample variance of 4000 draws has relative standard error √(2/4000) ≈ 2.2 %;
        // 10 % is about 4.5 standard errors on each diagonal entry.
        for i in 0..9 {
            let ratio = cov[(i, i)] / bound.covariance[(i, i)];
            assert!((ratio - 1.0).abs() < 0.1, "entry {i}: MC/CRB = {ratio}");
        }
        let tr: f64 = (6..9).map(|i| cov[(i, i)]).sum();
        assert!(
            (tr / bound.rate_mse() - 1.0).abs() < 0.06,
            "trace ratio {}",
            tr / bound.rate_mse()
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]

        /// The second-order Bhattacharyya bound is at least the Cramér–Rao bound (finite where
        /// that one is), and its excess over it is of relative order σ²: near σ → 0, quartering
        /// σ divides the excess by 16. The expansion is not uniform (a random draw had an excess
        /// of 0.07 whose quarter-σ value was 8.5 times smaller, not 16: there the σ⁴ term is
        /// about −½ the σ² one), so the ratio is checked where the excess is about 1e-5, σ
        /// rescaled to it.
        #[test]
        fn bhattacharyya_is_above_the_bound_by_order_sigma_squared(
            (layout, m) in (9usize..=16).prop_flat_map(|n| (
                testkit::layout(n, 0.3),
                testkit::motion(10.0, 20.0, 5.0),
            )),
            sigma in 1e-3..1e-2f64,
        ) {
            prop_assume!(m.ang_rate.norm() > 1.0);
            let w = m.ang_rate;
            // (relative excess, condition number of the Fisher matrix in equilibrated units)
            let excess = |sigma: f64| -> Option<(f64, f64)> {
                let model = CrbModel::uniform(&layout, sigma).ok()?;
                let crb = model.at(&w).ok()?;
                let bb = model.bhattacharyya_rate_mse(&w);
                let c = &crb.covariance;
                let corr = SMatrix::<f64, 9, 9>::from_fn(|i, j| c[(i, j)] / (c[(i, i)] * c[(j, j)]).sqrt());
                let e = SymmetricEigen::new(corr).eigenvalues;
                Some(((bb - crb.rate_mse()) / crb.rate_mse(), e.max() / e.min()))
            };
            let Some((ex0, cond)) = excess(sigma) else {
                return Err(TestCaseError::reject("ill-conditioned H or a singular rate"));
            };
            // The two bounds come by different factorisations: their rounding is about
            // cond·1e-16 relative.
            prop_assert!(ex0.is_finite() && ex0 >= -1e-12 * cond, "excess {ex0} (cond {cond:.1e})");
            prop_assume!(ex0 > 1e-12 * cond);
            let mut s = sigma * (1e-5 / ex0).sqrt();
            let mut ex = excess(s).expect("the same layout and rate").0;
            if !(1e-6..=1e-4).contains(&ex) {
                s *= (1e-5 / ex).sqrt();
                ex = excess(s).expect("the same layout and rate").0;
            }
            prop_assume!((1e-6..=1e-4).contains(&ex));
            let ex4 = excess(s / 4.0).expect("the same layout and rate").0;
            // Rounding must be far below the quarter-σ excess (about 6e-7) for the ratio to
            // mean anything.
            prop_assume!(1e-16 * cond < 1e-3 * ex4);
            let r = ex / ex4;
            // At an excess of 1e-5 the σ⁴ term moves the ratio by well under 1 % unless it is
            // hundreds of times the σ² term's square; 15–17 leaves room for that.
            prop_assert!((15.0..=17.0).contains(&r), "excess ratio {r} ({ex} / {ex4}, σ = {s})");
        }
    }

    /// The bound's Woodbury route against the Schur complement `F − C D⁻¹ Cᵀ` formed
    /// directly, on samples where the direct route keeps its digits (excess over the CRB from
    /// 1e-4 to 2: σ = 0.01 … 0.3 m/s² at |Ω| ≈ 1 rad/s): equal to 1e-9 relative.
    #[test]
    fn bhattacharyya_woodbury_route_is_the_schur_complement() {
        for (seed, sigma) in [(7, 0.01), (8, 0.03), (9, 0.1), (10, 0.3)] {
            let layout = simgen::random_layout(11, 0.3, seed);
            let rate = Vec3::new(0.6, -0.5, 0.5);
            let model = CrbModel::uniform(&layout, sigma).unwrap();
            let b = model.bhattacharyya_blocks(&rate).unwrap();
            let (c, d) = b.moments();
            let schur = &b.f - &c * d.cholesky().unwrap().solve(&c.transpose());
            let inv = schur.try_inverse().unwrap();
            let direct: f64 = (6..9).map(|i| inv[(i, i)] / b.scale[i].powi(2)).sum();
            let bb = model.bhattacharyya_rate_mse(&rate);
            let crb = model.at(&rate).unwrap().rate_mse();
            assert!(bb > crb * (1.0 + 1e-5), "seed {seed}: no excess to compare");
            assert!(
                (bb - direct).abs() <= 1e-9 * direct,
                "seed {seed}: {bb} against {direct}"
            );
        }
    }

    /// The Bhattacharyya matrix by another route: the covariance of the scores `∂l` and of
    /// `∂²l + ∂l ∂lᵀ` (`l` the log-density), formed from central differences of `l` itself
    /// over 50 000 noise draws, against the closed-form moments of `bhattacharyya_blocks`.
    /// At σ = 0.1 m/s² and |Ω| ≈ 0.8 rad/s, where the bound is twice the Cramér–Rao bound: the
    /// test fails when the cross moments `C` are off by 30 % or the `F ⊗ F` terms are
    /// replaced by `2 F_ac F_bd`; the pointwise check covers the second derivatives `h`.
    #[test]
    fn bhattacharyya_blocks_are_the_moments_of_the_scores() {
        use rand::RngExt;
        let layout = simgen::random_layout(10, 0.3, 7);
        let m = Motion::new(
            Vec3::new(1.0, 2.0, 9.8),
            Vec3::new(5.0, -3.0, 2.0),
            Vec3::new(0.6, -0.4, 0.3),
        );
        let sigma = 0.1;
        let model = CrbModel::uniform(&layout, sigma).unwrap();
        let b = model.bhattacharyya_blocks(&m.ang_rate).unwrap();
        let x0 = m.to_array();
        // Steps of H = 1e-3 in the equilibrated parameters (unit information each).
        const H: f64 = 1e-3;
        let step: Vec<f64> = b.scale.iter().map(|s| H / s).collect();
        let at = |dx: &[(usize, f64)]| {
            let mut x = x0;
            for &(k, v) in dx {
                x[k] += v * step[k];
            }
            layout.outputs(&Motion::from_array(&x))
        };
        // Every point the differences need, computed once: l then costs a dot product a draw.
        let mut points = vec![at(&[])];
        for k in 0..9 {
            points.push(at(&[(k, 1.0)]));
            points.push(at(&[(k, -1.0)]));
        }
        for &(a, c) in PAIRS.iter() {
            for (sa, sc) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                points.push(at(&[(a, sa), (c, sc)]));
            }
        }
        let mu = points[0].clone();
        let np = PAIRS.len();
        let dim = 9 + np;
        let mut rng = simgen::rng(11, simgen::Stream::SensorNoise);
        const DRAWS: usize = 50_000;
        let mut sum = DMatrix::<f64>::zeros(dim, dim);
        let mut sum2 = DMatrix::<f64>::zeros(dim, dim);
        let mut z = vec![0.0; dim];
        for _ in 0..DRAWS {
            let y: Vec<f64> = mu
                .iter()
                .map(|v| {
                    // Box–Muller.
                    let (u1, u2): (f64, f64) = (rng.random_range(1e-300..1.0), rng.random());
                    v + sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
                })
                .collect();
            let l: Vec<f64> = points
                .iter()
                .map(|p| {
                    -0.5 * p
                        .iter()
                        .zip(&y)
                        .map(|(pi, yi)| ((yi - pi) / sigma).powi(2))
                        .sum::<f64>()
                })
                .collect();
            for k in 0..9 {
                z[k] = (l[1 + 2 * k] - l[2 + 2 * k]) / (2.0 * H);
            }
            for (p, &(a, c)) in PAIRS.iter().enumerate() {
                let q = &l[19 + 4 * p..23 + 4 * p];
                let second = if a == c {
                    // The (+,+) and (−,−) points are ±2 steps along a.
                    (q[0] - 2.0 * l[0] + q[3]) / (4.0 * H * H)
                } else {
                    (q[0] - q[1] - q[2] + q[3]) / (4.0 * H * H)
                };
                z[9 + p] = second + z[a] * z[c];
            }
            // Pointwise: the differences are the closed-form scores of this draw's whitened
            // noise e (v = gᵀe, w_ab = eᵀh_ab − F_ab + v_a v_b) to truncation and rounding
            // (the log-density is quartic, so the truncation is ~H² times its third and fourth
            // derivatives, O(1) in these units, and the rounding ~1e-16·|l|/H²: 1e-6 covers both).
            let e =
                DVector::from_iterator(mu.len(), y.iter().zip(&mu).map(|(y, m)| (y - m) / sigma));
            let v = b.g.transpose() * &e;
            let he = b.h.transpose() * &e;
            for k in 0..dim {
                let closed = if k < 9 {
                    v[k]
                } else {
                    let (a, c) = PAIRS[k - 9];
                    he[k - 9] - b.f[(a, c)] + v[a] * v[c]
                };
                let tol = 1e-6 * (1.0 + closed.abs());
                assert!(
                    (z[k] - closed).abs() <= tol,
                    "score {k}: {} vs {closed}",
                    z[k]
                );
            }
            for i in 0..dim {
                for j in 0..dim {
                    let v = z[i] * z[j];
                    sum[(i, j)] += v;
                    sum2[(i, j)] += v * v;
                }
            }
        }
        let n = DRAWS as f64;
        let (c, d) = b.moments();
        let want = |i: usize, j: usize| match (i < 9, j < 9) {
            (true, true) => b.f[(i, j)],
            (true, false) => c[(i, j - 9)],
            (false, true) => c[(j, i - 9)],
            (false, false) => d[(i - 9, j - 9)],
        };
        let mut worst: f64 = 0.0;
        for i in 0..dim {
            for j in 0..dim {
                let mean = sum[(i, j)] / n;
                let se = ((sum2[(i, j)] / n - mean * mean) / n).sqrt();
                worst = worst.max((mean - want(i, j)).abs() / se.max(1e-12));
            }
        }
        // 2 916 entries (1 485 distinct), each a mean of 50 000 draws: |z| beyond 5.5 has a
        // chance of about 4e-8 each, so one such entry anywhere is a wrong moment.
        assert!(worst < 5.5, "largest |MC − closed form| / SE = {worst}");
    }

    /// Monte Carlo of the maximum likelihood refined from the truth, on antithetic pairs of
    /// noise draws `±e`: per pair the mean of `|δ|²` over the two, minus `|a₁|²`
    /// (`a₁ = (JᵀJ)⁻¹Jᵀε`, the first-order error of the same draw, whose mean is the
    /// Cramér–Rao bound exactly). The odd orders of the expansion cancel in the pair and the
    /// first order is subtracted, so what is left has mean `E|a₂|² + 2E a₁·a₃ + O(σ⁶)` and a
    /// standard deviation of order `σ⁴` too, not `σ³`: its relative Monte Carlo error does
    /// not grow as `σ → 0`.
    struct SecondOrderMc {
        /// Mean and standard error of the pair statistic, for the ML and the bias-corrected ML.
        ml: (f64, f64),
        corrected: (f64, f64),
        /// Mean of `(δ⁺ + δ⁻)/2` (the bias to order σ²) and the standard error of each component.
        bias: (Vec3, Vec3),
    }

    fn second_order_mc(
        layout: &Layout,
        m: &Motion,
        sigma: f64,
        unit_noise: &[Vec<f64>],
    ) -> SecondOrderMc {
        let proj = Projection::new(layout, None).unwrap();
        let model = CrbModel::uniform(layout, sigma).unwrap();
        let w = m.ang_rate;
        let y0 = layout.outputs(m);
        let jac = Matrix3xX::from_fn(proj.equations(), |k, l| 2.0 * (proj.forms()[l] * w)[k]);
        let normal = (&jac * jac.transpose()).try_inverse().unwrap();
        let opts = RefineOptions::default();
        let (mut q, mut qc, mut b) = (Vec::new(), Vec::new(), Vec::new());
        for e in unit_noise {
            let mut d2 = [0.0; 2];
            let mut dc2 = [0.0; 2];
            let mut mean = Vec3::zeros();
            let mut a1 = Vec3::zeros();
            for (k, sign) in [1.0, -1.0].into_iter().enumerate() {
                let y: Vec<f64> = y0
                    .iter()
                    .zip(e)
                    .map(|(y, e)| y + sign * sigma * e)
                    .collect();
                let r = proj.reduce(&y).unwrap();
                let fit = refine(&proj, &y, w, &opts).unwrap();
                assert_eq!(fit.termination, crate::ml::Termination::Converged);
                let d = fit.motion.ang_rate - w;
                if k == 0 {
                    let eps = DVector::from_iterator(
                        proj.equations(),
                        proj.forms()
                            .iter()
                            .zip(&r.rhs)
                            .map(|(a, p)| p - w.dot(&(a * w))),
                    );
                    a1 = normal * (&jac * eps);
                }
                let bias = model.second_order_rate(&fit.motion.ang_rate).unwrap().bias;
                d2[k] = d.norm_squared();
                dc2[k] = (d - bias).norm_squared();
                mean += d * 0.5;
            }
            q.push(0.5 * (d2[0] + d2[1]) - a1.norm_squared());
            qc.push(0.5 * (dc2[0] + dc2[1]) - a1.norm_squared());
            b.push(mean);
        }
        let stats = |v: &[f64]| {
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
            (mean, (var / n).sqrt())
        };
        let n = b.len() as f64;
        let bm = b.iter().fold(Vec3::zeros(), |a, x| a + x) / n;
        let bse = b
            .iter()
            .fold(Vec3::zeros(), |a, x| a + (x - bm).map(|v| v * v))
            .map(|v| (v / (n - 1.0) / n).sqrt());
        SecondOrderMc {
            ml: stats(&q),
            corrected: stats(&qc),
            bias: (bm, bse),
        }
    }

    /// Unit Gaussian noise, `draws` samples of `n` sensors.
    fn unit_noise(n: usize, draws: usize, seed: u64) -> Vec<Vec<f64>> {
        let layout = simgen::random_layout(n, 0.3, 1);
        let m = Motion::new(Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
        let y0 = layout.outputs(&m);
        sensor_outputs(
            &layout,
            &vec![m; draws],
            SensorNoise::Gaussian { sigma: 1.0 },
            seed,
        )
        .into_iter()
        .map(|y| y.iter().zip(&y0).map(|(a, b)| a - b).collect())
        .collect()
    }

    /// The second-order moments against a Monte Carlo of the refinement from the truth
    /// ([`second_order_mc`], 16 000 antithetic pairs) on random layouts of 9–12 sensors at a
    /// weak rate (|Ω| ≈ 0.78 rad/s, bounds 10²–10⁴ times those at 10 rad/s), σ set so that the
    /// ML's predicted excess over the Cramér–Rao bound is 1e-3 of it: the excess of the ML and
    /// of the bias-corrected ML and each component of the bias agree within 4 standard errors
    /// (plus 2 % of the prediction for the terms of order σ⁶). At σ/4, the same draws scaled,
    /// the Monte Carlo excess is 16 times smaller (15–17) and agrees again. On these layouts
    /// the test fails when the normal-curvature term `R` or the cross moment `X` is left out
    /// or the tangential term `S` is counted fully instead of halved.
    #[test]
    fn second_order_moments_match_a_monte_carlo_of_the_refinement() {
        let m = Motion::new(
            Vec3::new(1.0, 2.0, 9.8),
            Vec3::new(5.0, -3.0, 2.0),
            Vec3::new(0.6, -0.4, 0.3),
        );
        for (n, seed) in [(9, 3), (10, 7), (10, 1007), (11, 9), (12, 4)] {
            let layout = simgen::random_layout(n, 0.3, seed);
            let noise = unit_noise(n, 16_000, seed + 100);
            let unit = CrbModel::uniform(&layout, 1.0)
                .unwrap()
                .second_order_rate(&m.ang_rate)
                .unwrap();
            let c = (unit.ml_mse() - unit.crb_mse()) / unit.crb_mse();
            let s0 = (1e-3 / c.abs()).sqrt();
            let mut mc_excess = Vec::new();
            for sigma in [s0, s0 / 4.0] {
                let so = CrbModel::uniform(&layout, sigma)
                    .unwrap()
                    .second_order_rate(&m.ang_rate)
                    .unwrap();
                let crb = so.crb_mse();
                let mc = second_order_mc(&layout, &m, sigma, &noise);
                for (what, pred, (mean, se)) in [
                    ("ML", so.ml_mse() - crb, mc.ml),
                    ("bias-corrected ML", so.corrected_mse() - crb, mc.corrected),
                ] {
                    assert!(
                        (mean - pred).abs() <= 4.0 * se + 0.02 * pred.abs(),
                        "N = {n}, seed {seed}, σ = {sigma:.3e}: {what} excess / CRB predicted \
                         {:.4e}, Monte Carlo {:.4e} ± {:.1e}",
                        pred / crb,
                        mean / crb,
                        se / crb
                    );
                }
                for k in 0..3 {
                    let (mean, se) = (mc.bias.0[k], mc.bias.1[k]);
                    assert!(
                        (mean - so.bias[k]).abs() <= 4.0 * se + 0.02 * so.bias[k].abs(),
                        "N = {n}, seed {seed}, σ = {sigma:.3e}: bias {k} predicted {:.4e}, \
                         Monte Carlo {mean:.4e} ± {se:.1e}",
                        so.bias[k]
                    );
                }
                mc_excess.push(mc.ml.0 / crb);
            }
            let r = mc_excess[0] / mc_excess[1];
            assert!(
                (15.0..=17.0).contains(&r),
                "N = {n}, seed {seed}: quartering σ divides the relative Monte Carlo excess by {r}"
            );
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]

        /// The bias-corrected ML's second-order mean squared error is at least the
        /// second-order Bhattacharyya bound (to order σ⁴, compared where the bound's excess
        /// over the Cramér–Rao bound is about 1e-5), and equals it at N = 9, where the
        /// projected model has as many equations as unknowns and no normal curvature (`R = 0`,
        /// module doc). Also: the order-σ² term is the Cramér–Rao bound of [`CrbModel::at`].
        #[test]
        fn corrected_second_order_is_above_the_bhattacharyya_bound(
            (layout, m) in (9usize..=16).prop_flat_map(|n| (
                testkit::layout(n, 0.3),
                testkit::motion(10.0, 20.0, 5.0),
            )),
            sigma in 1e-3..1e-2f64,
        ) {
            prop_assume!(m.ang_rate.norm() > 1.0);
            let w = m.ang_rate;
            let n = layout.len();
            // (Bhattacharyya excess, corrected ML excess, condition number of the equilibrated
            // Fisher matrix, relative distance of the second-order CRB to that of `at`)
            let at = |sigma: f64| -> Option<(f64, f64, f64, f64)> {
                let model = CrbModel::uniform(&layout, sigma).ok()?;
                let crb = model.at(&w).ok()?;
                let so = model.second_order_rate(&w).ok()?;
                let bb = model.bhattacharyya_rate_mse(&w);
                let c = &crb.covariance;
                let corr = SMatrix::<f64, 9, 9>::from_fn(|i, j| c[(i, j)] / (c[(i, i)] * c[(j, j)]).sqrt());
                let e = SymmetricEigen::new(corr).eigenvalues;
                let base = crb.rate_mse();
                Some((
                    (bb - base) / base,
                    (so.corrected_mse() - base) / base,
                    e.max() / e.min(),
                    (so.crb_mse() - base).abs() / base,
                ))
            };
            let Some((ex0, _, cond, crb_diff)) = at(sigma) else {
                return Err(TestCaseError::reject("ill-conditioned H or a singular rate"));
            };
            prop_assert!(crb_diff <= 1e-9 * cond, "second-order CRB off by {crb_diff:.1e} (cond {cond:.1e})");
            prop_assume!(ex0 > 1e-12 * cond);
            let mut s = sigma * (1e-5 / ex0).sqrt();
            let (mut bb, mut corrected, _, _) = at(s).expect("the same layout and rate");
            if !(1e-6..=1e-4).contains(&bb) {
                s *= (1e-5 / bb).sqrt();
                (bb, corrected, _, _) = at(s).expect("the same layout and rate");
            }
            prop_assume!((1e-6..=1e-4).contains(&bb));
            // Rounding of the two routes (~cond·1e-16) far below the excess.
            prop_assume!(1e-16 * cond < 1e-3 * bb);
            prop_assert!(corrected >= bb * (1.0 - 1e-2), "N = {n}: corrected {corrected:.6e} < Bhattacharyya {bb:.6e}");
            if n == 9 {
                prop_assert!(corrected <= bb * (1.0 + 1e-2), "N = 9: corrected {corrected:.6e} ≠ Bhattacharyya {bb:.6e}");
            }
        }
    }

    #[test]
    fn second_order_refusals() {
        let layout = simgen::random_layout(10, 0.3, 1);
        let model = CrbModel::uniform(&layout, 0.01).unwrap();
        assert!(matches!(
            model.second_order_rate(&Vec3::zeros()),
            Err(ReconError::RankDeficient { .. })
        ));
        assert!(matches!(
            model.second_order_rate(&Vec3::new(1.0, f64::INFINITY, 0.0)),
            Err(ReconError::NonFinite { .. })
        ));
        let nine = simgen::random_layout(9, 0.3, 8);
        let model = CrbModel::uniform(&nine, 0.01).unwrap();
        // On the cone of the worst direction: refused, or (the direction is polished to
        // about 1e-9, above the rank threshold) a bound far above that of a generic rate.
        let w = model.worst_direction();
        let generic = model.second_order_rate(&Vec3::new(1.0, 2.0, 3.0)).unwrap();
        match model.second_order_rate(&(w.direction * 2.0)) {
            Err(ReconError::RankDeficient { .. }) => {}
            Ok(s) => assert!(s.crb_mse() > 1e6 * generic.crb_mse(), "{}", s.crb_mse()),
            Err(e) => panic!("{e}"),
        }
        // The excess over the bound is of relative order σ²/|Ω|⁴: doubling the rate at the same
        // σ divides it by 16, and the bound by 4.
        let a = generic;
        let b = model.second_order_rate(&Vec3::new(2.0, 4.0, 6.0)).unwrap();
        let ex = |s: &SecondOrder| (s.ml_mse() - s.crb_mse()) / s.crb_mse();
        assert!((a.crb_mse() / b.crb_mse() - 4.0).abs() < 1e-9);
        assert!((ex(&a) / ex(&b) - 16.0).abs() < 1e-6);
    }

    #[test]
    fn worst_direction_finds_the_cone_for_nine_sensors() {
        let nine = simgen::random_layout(9, 0.3, 8);
        let model = CrbModel::uniform(&nine, 0.01).unwrap();
        let w = model.worst_direction();
        assert!(w.singular && w.rate_sigma_at_unit_rate.is_infinite());
        // On the cone det[A₁u, A₂u, A₃u] = 0 (relative to the product of the column norms).
        let proj = Projection::new(&nine, None).unwrap();
        let a = proj.forms();
        let cols =
            Mat3::from_columns(&[a[0] * w.direction, a[1] * w.direction, a[2] * w.direction]);
        let norms: f64 = cols.column_iter().map(|c| c.norm()).product();
        assert!(
            cols.determinant().abs() <= 1e-6 * norms,
            "det {}",
            cols.determinant()
        );
        assert!(
            model.rate_bound(&(w.direction * 2.0))
                > 1e3 * model.rate_bound(&(Vec3::new(1.0, 1.0, 1.0).normalize() * 2.0))
        );
    }

    #[test]
    fn worst_direction_is_a_maximum_for_sixteen_sensors() {
        let layout = simgen::random_layout(16, 0.3, 8);
        let model = CrbModel::uniform(&layout, 0.01).unwrap();
        let w = model.worst_direction();
        assert!(!w.singular && w.rate_sigma_at_unit_rate.is_finite());
        let b = model.at(&w.direction).unwrap();
        // The largest 1-σ at unit rate: √λ_max of the Ω block.
        let block = b.covariance.fixed_view::<3, 3>(6, 6).into_owned();
        let worst = SymmetricEigen::new(block).eigenvalues.max().sqrt();
        assert!((worst / w.rate_sigma_at_unit_rate - 1.0).abs() < 1e-6);
        let mut rng = simgen::rng(3, simgen::Stream::Design);
        use rand::RngExt;
        for _ in 0..300 {
            let u = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if u.norm() < 0.1 {
                continue;
            }
            let b = model.at(&u.normalize()).unwrap();
            let block = b.covariance.fixed_view::<3, 3>(6, 6).into_owned();
            let s = SymmetricEigen::new(block).eigenvalues.max().sqrt();
            assert!(
                s <= w.rate_sigma_at_unit_rate * (1.0 + 1e-6),
                "{s} > {}",
                w.rate_sigma_at_unit_rate
            );
        }
    }

    #[test]
    fn refusals() {
        let layout = simgen::random_layout(10, 0.3, 1);
        let model = CrbModel::uniform(&layout, 0.01).unwrap();
        assert!(matches!(
            model.at(&Vec3::zeros()),
            Err(ReconError::RankDeficient { .. })
        ));
        assert!(model.rate_bound(&Vec3::zeros()).is_infinite());
        assert!(matches!(
            model.at(&Vec3::new(f64::NAN, 0.0, 0.0)),
            Err(ReconError::NonFinite { .. })
        ));
        assert!(matches!(
            CrbModel::uniform(&layout, 0.0),
            Err(ReconError::BadOption { .. })
        ));
        assert!(matches!(
            CrbModel::new(&layout, &[0.01; 3]),
            Err(ReconError::BadOption { .. })
        ));
        assert!(matches!(
            CrbModel::uniform(&simgen::random_layout(8, 0.3, 1), 0.01),
            Err(ReconError::TooFewSensors { .. })
        ));
        // The bound scales as σ/|Ω| for Ω and as σ for σ_L (at large |Ω|, the Ω block decouples).
        let b1 = model.at(&Vec3::new(1.0, 2.0, 3.0)).unwrap();
        let b2 = CrbModel::uniform(&layout, 0.02)
            .unwrap()
            .at(&Vec3::new(2.0, 4.0, 6.0))
            .unwrap();
        assert!((b2.ang_rate - b1.ang_rate).norm() <= 1e-9 * b1.ang_rate.norm());
    }
}
