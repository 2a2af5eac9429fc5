//! The Cramér–Rao bound of one sample, and the layout diagnostics built on the same matrices.
//!
//! # The bound
//!
//! With independent Gaussian noise of standard deviation `σ_j` on the output `y_j = k_j p_j + b_j`
//! of sensor `j`, the Fisher information of one sample about `x = [σ_L, Ω̇, Ω]` is
//!
//! ```text
//! F = Σ_j (k_j/σ_j)² g_j g_jᵀ,      g_j = [s_jᵀ, c_jᵀ, 2(M_j Ω)ᵀ]ᵀ     (NOTES §4)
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
//! direction `u` of `Ω` where the bound is largest. For `N = 9` (`J_r` square) it is unbounded on
//! the cone `det[A₁u, A₂u, A₃u] = 0`; for `N ≥ 10` it is generically finite.
//! [`CrbModel::worst_direction`] scans a Fibonacci lattice of the half sphere (the bound is even
//! in `u`) and polishes the worst point by a shrinking pattern search.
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

use crate::ReconError;
use crate::ml::Projection;

/// Rank and 2-norm condition number of a matrix, from its singular values.
#[derive(Clone, Debug, PartialEq)]
pub struct Conditioning {
    /// Numerical rank: singular values above `max(rows, cols) · ε · s_max`.
    pub rank: usize,
    /// `s_max / s_min` over all `min(rows, cols)` singular values (infinite when `s_min = 0`).
    pub condition: f64,
    /// Singular values, nonincreasing.
    pub singular_values: Vec<f64>,
}

/// Rank and condition number of `m`.
///
/// # Panics
/// If `m` is empty or holds a non-finite value (matrices built from a validated layout never do).
pub fn conditioning(m: &DMatrix<f64>) -> Conditioning {
    let (_, s, _) = full_svd(m);
    let smax = s.first().copied().unwrap_or(0.0);
    let tol = m.nrows().max(m.ncols()) as f64 * f64::EPSILON * smax;
    let rank = s.iter().filter(|v| **v > tol).count();
    let smin = s.last().copied().unwrap_or(0.0);
    let condition = if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    };
    Conditioning {
        rank,
        condition,
        singular_values: s,
    }
}

/// The N×6 matrix `H` with rows `[s_jᵀ, c_jᵀ]`: how `(σ_L, Ω̇)` enter the calibrated outputs.
pub fn h_matrix(layout: &Layout) -> DMatrix<f64> {
    let mut h = DMatrix::zeros(layout.len(), 6);
    for (j, s) in layout.sensors().iter().enumerate() {
        let (d, c) = (s.direction(), s.lever());
        for k in 0..3 {
            h[(j, k)] = d[k];
            h[(j, 3 + k)] = c[k];
        }
    }
    h
}

/// Full SVD `m = U diag(s) Vᵀ` (U square, s nonincreasing) via faer.
///
/// # Panics
/// If the SVD does not converge, which faer reports only for non-finite input.
pub(crate) fn full_svd(m: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>, DMatrix<f64>) {
    let a = faer::Mat::<f64>::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)]);
    let svd = a.svd().expect("SVD of a finite matrix converges");
    let (u, v) = (svd.U(), svd.V());
    let s = svd.S().column_vector();
    let k = m.nrows().min(m.ncols());
    (
        DMatrix::from_fn(u.nrows(), u.ncols(), |i, j| u[(i, j)]),
        (0..k).map(|i| s[i]).collect(),
        DMatrix::from_fn(v.nrows(), v.ncols(), |i, j| v[(i, j)]),
    )
}

/// Checks a per-sensor noise vector (length `N`, finite, positive).
pub(crate) fn check_noise(layout: &Layout, sigma: &[f64]) -> Result<(), ReconError> {
    if sigma.len() != layout.len() {
        return Err(ReconError::BadOption(format!(
            "{} noise levels given for a layout of {} sensors",
            sigma.len(),
            layout.len()
        )));
    }
    for (s, v) in layout.sensors().iter().zip(sigma) {
        if !v.is_finite() {
            return Err(ReconError::NonFinite {
                what: format!("the noise level of sensor '{}'", s.name()),
            });
        }
        if *v <= 0.0 {
            return Err(ReconError::BadOption(format!(
                "the noise level of sensor '{}' is {v}, it must be positive",
                s.name()
            )));
        }
    }
    Ok(())
}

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
    /// Weighted rows `(k_j/σ_j) [s_jᵀ, c_jᵀ]` and `(k_j/σ_j) M_j`.
    rows: Vec<([f64; 6], Mat3)>,
    projection: Projection,
}

impl CrbModel {
    /// Sets up the bound for `layout` with per-sensor noise `sigma` (m/s², layout order).
    ///
    /// Needs `N ≥ 9` (below that `Ω` is never identifiable from one sample) and `H` of rank 6.
    pub fn new(layout: &Layout, sigma: &[f64]) -> Result<Self, ReconError> {
        check_noise(layout, sigma)?;
        let projection = Projection::new(layout, Some(sigma))?;
        let rows = layout
            .sensors()
            .iter()
            .zip(sigma)
            .map(|(s, sig)| {
                let w = s.scale().abs() / sig;
                let (d, c) = (s.direction() * w, s.lever() * w);
                ([d.x, d.y, d.z, c.x, c.y, c.z], s.quadratic_form() * w)
            })
            .collect();
        Ok(Self { rows, projection })
    }

    /// The same noise level `sigma` (m/s²) on every sensor.
    pub fn uniform(layout: &Layout, sigma: f64) -> Result<Self, ReconError> {
        Self::new(layout, &vec![sigma; layout.len()])
    }

    /// The full bound at rate `rate` (rad/s). A singular Fisher matrix (`Ω = 0`, or `Ω` on a
    /// singular direction of a 9-sensor layout) is refused with [`ReconError::RankDeficient`].
    pub fn at(&self, rate: &Vec3) -> Result<Crb, ReconError> {
        if !rate.iter().all(|v| v.is_finite()) {
            return Err(ReconError::NonFinite {
                what: "the angular rate".into(),
            });
        }
        let n = self.rows.len();
        let mut j = DMatrix::zeros(n, 9);
        for (r, (hc, m)) in self.rows.iter().enumerate() {
            let g = m * rate * 2.0;
            for k in 0..6 {
                j[(r, k)] = hc[k];
            }
            for k in 0..3 {
                j[(r, 6 + k)] = g[k];
            }
        }
        let (_, s, v) = full_svd(&j);
        let tol = 1e-12 * s[0];
        let rank = s.iter().filter(|x| **x > tol).count();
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
        let mut cov = SMatrix::<f64, 9, 9>::zeros();
        for (k, sk) in s.iter().enumerate() {
            let vk = SMatrix::<f64, 9, 1>::from_fn(|i, _| v[(i, k)]);
            cov += vk * vk.transpose() / (sk * sk);
        }
        let sd = |i: usize| cov[(i, i)].sqrt();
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
        let n = self.projection.normal_matrix(rate);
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
        tr.sqrt()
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
                1.0 / best.sqrt()
            },
            singular,
        }
    }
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
