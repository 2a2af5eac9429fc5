//! The weighted elimination of `σ_L` and `Ω̇` (paper eq. 15–16), set up once per layout, below
//! every solver: [`Projection`] (weighted, for the maximum-likelihood solvers, the Cramér–Rao
//! bound and the recursive estimators) and [`Elimination`] (unit weights, for the branch
//! solvers), both built by one routine.
//!
//! # The math
//! Stacking the calibrated outputs `p_j = (y_j − b_j)/k_j` gives `p = H [σ_L; Ω̇] + q(Ω)` with
//! rows `H_j = [s_jᵀ c_jᵀ]` and `q_j(Ω) = Ωᵀ M_j Ω`. With weights `w_j` (`|k_j|/σ_j` for
//! [`Projection`], 1 for [`Elimination`]) the SVD of the weighted `H_w = diag(w) H = U S Vᵀ`
//! (full `U`, [`crate::linalg::svd`]) splits `U = [U₁ K]`: the last `N − 6` columns `K` span the
//! left null space of `H_w`, so with `B = Kᵀ diag(w)`
//!
//! ```text
//! B p = B q(Ω),   i.e.   Ωᵀ A_ℓ Ω = P_ℓ,   A_ℓ = Σ_j B_ℓj M_j,   P = B p,
//! ```
//!
//! and for known `Ω`, `[σ_L; Ω̇] = E (p − q(Ω))` with `E = H_w⁺ diag(w) = V S⁻¹ U₁ᵀ diag(w)`,
//! the weighted least-squares solution. `‖P − [ΩᵀA_ℓΩ]‖²` is the weighted residual minimised
//! over `(σ_L, Ω̇)` (the *variable projection* of [`crate::ml`]). `H_w` is refused when its rank
//! is below 6 (the combination of `(σ_L, Ω̇)` no sensor sees is named) or its condition number is
//! above [`MAX_CONDITION`]; `N ≤ 6` leaves no equation and is refused too.

use kinematics::{Layout, Mat3, Motion, Vec3};
use nalgebra::DMatrix;

use crate::error::ReconError;
use crate::linalg::{ColumnMap, MAX_CONDITION, h_matrix, svd};
use crate::solver::check_noise;

/// Everything one weighted split of `H` gives.
#[derive(Clone, Debug)]
struct Split {
    h: DMatrix<f64>,
    /// `K`, N×(N−6).
    k: DMatrix<f64>,
    /// `B = Kᵀ diag(w)`, (N−6)×N.
    b: DMatrix<f64>,
    /// `B` again, as the per-sample map of [`Split::project`].
    b_map: ColumnMap,
    /// `E = H_w⁺ diag(w)`, 6×N.
    e: DMatrix<f64>,
    /// `A_ℓ`, one per row of `B`.
    a: Vec<Mat3>,
    /// `M_j` per sensor.
    m: Vec<Mat3>,
    singular: [f64; 6],
    condition: f64,
    bias: Vec<f64>,
    scale: Vec<f64>,
    /// The `Ω̇` block of `(H_wᵀH_w)⁻¹`: the covariance of the back-substituted `Ω̇` at a
    /// given `Ω`, per unit noise variance of the weighted outputs.
    ang_accel_cov: Mat3,
}

impl Split {
    fn new(layout: &Layout, w: &[f64], who: &str) -> Result<Self, ReconError> {
        let n = layout.len();
        crate::linalg::check_sensor_count(layout)?;
        if n <= 6 {
            return Err(ReconError::TooFewSensors {
                solver: who.into(),
                need: 7,
                have: n,
            });
        }
        let h = h_matrix(layout);
        let mut hw = h.clone();
        for (j, wj) in w.iter().enumerate() {
            hw.row_mut(j).scale_mut(*wj);
        }
        let f = svd(&hw, "H = [s c]")?;
        let rank = f.rank();
        if rank < 6 {
            // The right singular vector of the smallest singular value is the combination of
            // (σ_L, Ω̇) that no sensor sees.
            let v: Vec<String> = (0..6).map(|i| format!("{:.3}", f.v[(i, 5)])).collect();
            return Err(ReconError::RankDeficient {
                matrix: "H = [s c]".into(),
                rank,
                need: 6,
                reason: format!(
                    "the combination [{}] of (σ_L, Ω̇) is seen by no sensor, so σ_L and Ω̇ \
                     cannot be separated from Ω",
                    v.join(", ")
                ),
            });
        }
        let condition = f.condition();
        if condition > MAX_CONDITION {
            return Err(ReconError::IllConditioned {
                matrix: "H = [s c]".into(),
                cond: condition,
                limit: MAX_CONDITION,
            });
        }
        let (u, v, s) = (&f.u, &f.v, &f.s);
        // Far below the condition limit the singular values themselves may still be out of
        // range (weights near 1e300): E would then hold infinities or zeros.
        if !s[..6].iter().all(|x| x.is_finite() && *x > 0.0) {
            return Err(ReconError::IllConditioned {
                matrix: "H = [s c] (weighted)".into(),
                cond: f64::INFINITY,
                limit: MAX_CONDITION,
            });
        }
        let eq = n - 6;
        let k = DMatrix::from_fn(n, eq, |i, l| u[(i, 6 + l)]);
        let b = DMatrix::from_fn(eq, n, |l, j| u[(j, 6 + l)] * w[j]);
        let e = DMatrix::from_fn(6, n, |r, j| {
            (0..6).map(|i| v[(r, i)] * u[(j, i)] / s[i]).sum::<f64>() * w[j]
        });
        let sensors = layout.sensors();
        let m: Vec<Mat3> = sensors.iter().map(|s| s.quadratic_form()).collect();
        let a = (0..eq)
            .map(|l| (0..n).fold(Mat3::zeros(), |acc, j| acc + m[j] * b[(l, j)]))
            .collect();
        let b_map = ColumnMap::new(eq, n, |l, j| b[(l, j)]);
        let split = Self {
            h,
            k,
            b,
            b_map,
            e,
            a,
            m,
            singular: std::array::from_fn(|i| s[i]),
            condition,
            ang_accel_cov: Mat3::from_fn(|r, c| {
                (0..6)
                    .map(|i| v[(3 + r, i)] * v[(3 + c, i)] / (s[i] * s[i]))
                    .sum()
            }),
            bias: sensors.iter().map(|s| s.bias()).collect(),
            scale: sensors.iter().map(|s| s.scale()).collect(),
        };
        if !(split.b.iter().all(|x| x.is_finite())
            && split.e.iter().all(|x| x.is_finite())
            && split.a.iter().all(|a| a.iter().all(|x| x.is_finite())))
        {
            return Err(ReconError::Numerical {
                what: "the elimination of σ_L and Ω̇".into(),
                reason: "a matrix entry overflowed (a layout or noise level out of range)".into(),
            });
        }
        Ok(split)
    }

    /// Calibrates `y` into `p`, checking length and finiteness.
    fn ideal(&self, y: &[f64], p: &mut [f64]) -> Result<(), ReconError> {
        let n = self.bias.len();
        if y.len() != n {
            return Err(ReconError::WrongLength {
                expected: n,
                got: y.len(),
            });
        }
        assert_eq!(p.len(), n, "output buffer length");
        for (j, (pj, yj)) in p.iter_mut().zip(y).enumerate() {
            if !yj.is_finite() {
                return Err(ReconError::NonFinite {
                    what: format!("the output of sensor {}", j + 1),
                });
            }
            *pj = (yj - self.bias[j]) / self.scale[j];
        }
        Ok(())
    }

    fn project(&self, p: &[f64], out: &mut [f64]) {
        assert_eq!(p.len(), self.bias.len(), "one output per sensor");
        assert_eq!(out.len(), self.a.len(), "one slot per equation");
        self.b_map.apply(p, out);
    }

    fn back_substitute(&self, p: &[f64], omega: &Vec3) -> (Vec3, Vec3) {
        assert_eq!(p.len(), self.bias.len(), "one output per sensor");
        let mut x = [0.0; 6];
        // `e` is 6×N stored by columns: column j is contiguous.
        for ((pj, mj), ej) in p.iter().zip(&self.m).zip(self.e.as_slice().chunks_exact(6)) {
            let r = pj - omega.dot(&(mj * omega));
            for (xi, e) in x.iter_mut().zip(ej) {
                *xi += e * r;
            }
        }
        (Vec3::new(x[0], x[1], x[2]), Vec3::new(x[3], x[4], x[5]))
    }
}

// ---------------------------------------------------------------------------------------------

/// The weighted projection of a layout: calibration, weights `|k_j|/σ_j` and the `A_ℓ` of the
/// module doc. Needs `N ≥ 7`; the maximum-likelihood solvers that need `N ≥ 9` check that
/// themselves.
#[derive(Clone, Debug)]
pub struct Projection {
    split: Split,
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
    /// order; `None` weights every sensor by `|k_j|` alike). Refuses `N ≤ 6`, bad noise levels
    /// ([`crate::Options::check`]'s rule), a rank-deficient `H` and a weighted `H` with condition
    /// number above [`MAX_CONDITION`].
    pub fn new(layout: &Layout, noise: Option<&[f64]>) -> Result<Self, ReconError> {
        if let Some(sig) = noise {
            check_noise(layout, sig)?;
        }
        let w: Vec<f64> = layout
            .sensors()
            .iter()
            .enumerate()
            .map(|(j, s)| s.scale().abs() / noise.map_or(1.0, |v| v[j]))
            .collect();
        Ok(Self {
            split: Split::new(layout, &w, "projection")?,
        })
    }

    /// Number of sensors `N`.
    pub fn sensors(&self) -> usize {
        self.split.bias.len()
    }

    /// Number of projected equations `N − 6`.
    pub fn equations(&self) -> usize {
        self.split.a.len()
    }

    /// The projected quadratic forms `A_ℓ`.
    pub fn forms(&self) -> &[Mat3] {
        &self.split.a
    }

    /// `B = Kᵀ diag(w)`, (N−6)×N: `P = B p`.
    pub fn b(&self) -> &DMatrix<f64> {
        &self.split.b
    }

    /// `E = H_w⁺ diag(w)`, 6×N: `[σ_L; Ω̇] = E (p − q(Ω))`.
    pub fn e(&self) -> &DMatrix<f64> {
        &self.split.e
    }

    /// The sensors' quadratic-form matrices `M_j` (layout order).
    pub fn m(&self) -> &[Mat3] {
        &self.split.m
    }

    /// The 2-norm condition number of the weighted `H`.
    pub fn condition(&self) -> f64 {
        self.split.condition
    }

    /// The covariance of the back-substituted `Ω̇` at a given `Ω` (the `Ω̇` block of
    /// `(H_wᵀH_w)⁻¹`), per unit noise variance of the weighted outputs: in (rad/s²)² when the
    /// noise levels are given, to be scaled by the noise variance otherwise.
    pub fn ang_accel_covariance(&self) -> Mat3 {
        self.split.ang_accel_cov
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

    /// [`Projection::reduce`] into existing buffers (no allocation once sized).
    pub fn reduce_into(&self, y: &[f64], out: &mut Reduced) -> Result<(), ReconError> {
        out.p.resize(self.sensors(), 0.0);
        out.rhs.resize(self.equations(), 0.0);
        self.split.ideal(y, &mut out.p)?;
        self.split.project(&out.p, &mut out.rhs);
        Ok(())
    }

    /// The projected cost `Σ_ℓ (P_ℓ − ΩᵀA_ℓΩ)²` at `omega`.
    pub fn cost(&self, r: &Reduced, omega: &Vec3) -> f64 {
        self.split
            .a
            .iter()
            .zip(&r.rhs)
            .map(|(a, p)| (p - omega.dot(&(a * omega))).powi(2))
            .sum()
    }

    /// The gradient of [`Projection::cost`] with respect to `Ω`.
    pub fn gradient(&self, r: &Reduced, omega: &Vec3) -> Vec3 {
        self.split
            .a
            .iter()
            .zip(&r.rhs)
            .fold(Vec3::zeros(), |g, (a, p)| {
                let aw = a * omega;
                g - aw * (4.0 * (p - omega.dot(&aw)))
            })
    }

    /// `J_rᵀ J_r = 4 Σ_ℓ (A_ℓΩ)(A_ℓΩ)ᵀ`: the Gauss–Newton matrix, and the inverse Cramér–Rao
    /// bound on `Ω` when the weights are the inverse noise variances.
    pub fn normal_matrix(&self, omega: &Vec3) -> Mat3 {
        self.split.a.iter().fold(Mat3::zeros(), |n, a| {
            let aw = a * omega;
            n + aw * aw.transpose() * 4.0
        })
    }

    /// `(σ_L, Ω̇) = E (p − q(Ω))` and the full motion at `omega`.
    pub fn back_substitute(&self, r: &Reduced, omega: &Vec3) -> Motion {
        let (accel, ang_accel) = self.split.back_substitute(&r.p, omega);
        Motion::new(accel, ang_accel, *omega)
    }
}

// ---------------------------------------------------------------------------------------------

/// The unit-weight elimination of `σ_L` and `Ω̇` for the branch solvers: `H`, `H⁺`, `K`, the
/// `A_ℓ` and the instrument corrections, computed once; per-sample helpers for `P = Kᵀ p`,
/// `q(Ω)` and the back-substitution. `K` has orthonormal columns, so white noise of σ on every
/// `p_j` is white noise of σ on every `P_ℓ`.
#[derive(Clone, Debug)]
pub struct Elimination {
    split: Split,
}

impl Elimination {
    /// Builds the elimination for `layout`; refuses `N ≤ 6` (no equation left for `Ω`), a
    /// rank-deficient `H` and one with condition number above [`MAX_CONDITION`].
    pub fn new(layout: &Layout) -> Result<Self, ReconError> {
        Ok(Self {
            split: Split::new(layout, &vec![1.0; layout.len()], "elimination")?,
        })
    }

    /// Number of sensors `N`.
    pub fn sensors(&self) -> usize {
        self.split.bias.len()
    }
    /// Number of equations for `Ω`, `N − 6`.
    pub fn equations(&self) -> usize {
        self.split.a.len()
    }
    /// `H` (N×6), rows `[s_jᵀ c_jᵀ]`.
    pub fn h(&self) -> &DMatrix<f64> {
        &self.split.h
    }
    /// The pseudo-inverse `H⁺` (6×N).
    pub fn h_pinv(&self) -> &DMatrix<f64> {
        &self.split.e
    }
    /// `K` (N×(N−6)): orthonormal columns spanning the left null space of `H`.
    pub fn k(&self) -> &DMatrix<f64> {
        &self.split.k
    }
    /// The symmetric matrices `A_ℓ = Σ_j K_jℓ M_j`, one per equation.
    pub fn a(&self) -> &[Mat3] {
        &self.split.a
    }
    /// The sensors' quadratic-form matrices `M_j` (layout order).
    pub fn m(&self) -> &[Mat3] {
        &self.split.m
    }
    /// The singular values of `H`, largest first.
    pub fn singular_values(&self) -> [f64; 6] {
        self.split.singular
    }
    /// The 2-norm condition number of `H`.
    pub fn condition(&self) -> f64 {
        self.split.condition
    }

    /// Removes the layout's bias and scale factor: `p_j = (y_j − b_j)/k_j`; checks the
    /// length and that every value is finite.
    pub fn ideal_outputs(&self, y: &[f64], p: &mut [f64]) -> Result<(), ReconError> {
        self.split.ideal(y, p)
    }

    /// `P = Kᵀ p` into `out` (length `N − 6`).
    pub fn project(&self, p: &[f64], out: &mut [f64]) {
        self.split.project(p, out)
    }

    /// `P = Kᵀ p` as a new vector.
    pub fn projected(&self, p: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.equations()];
        self.project(p, &mut out);
        out
    }

    /// `(σ_L, Ω̇) = H⁺ (p − q(Ω))`: the least-squares linear unknowns for a given `Ω`.
    pub fn back_substitute(&self, p: &[f64], omega: &Vec3) -> (Vec3, Vec3) {
        self.split.back_substitute(p, omega)
    }

    /// The full motion `(σ_L, Ω̇, Ω)` for a given `Ω` by [`Elimination::back_substitute`].
    pub fn motion(&self, p: &[f64], omega: &Vec3) -> Motion {
        let (accel, ang_accel) = self.back_substitute(p, omega);
        Motion::new(accel, ang_accel, *omega)
    }

    /// The residuals `Ωᵀ A_ℓ Ω − P_ℓ` of the projected equations, into `out`.
    pub fn equation_residuals(&self, omega: &Vec3, big_p: &[f64], out: &mut [f64]) {
        for ((o, a), p) in out.iter_mut().zip(&self.split.a).zip(big_p) {
            *o = omega.dot(&(a * omega)) - p;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use simgen::{SensorNoise, sensor_outputs};

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// The old route, written out independently: minimise the full weighted residual
        /// `‖W^{1/2}(y − b − k(H x + q(Ω)))‖` over x = (σ_L, Ω̇) by a dense nalgebra SVD solve.
        /// The projected cost equals its minimum and the back-substitution its minimiser, for
        /// N = 7…16, with instrument errors and per-sensor noise levels, and the unit-weight
        /// elimination gives the same motion on exact data.
        #[test]
        fn projection_equals_the_dense_solve(
            (layout, truth, w, sig, inst) in (7usize..=16).prop_flat_map(|n| (
                testkit::layout(n, 0.3),
                testkit::motion(10.0, 20.0, 5.0),
                testkit::vec3(5.0),
                proptest::collection::vec(0.005..0.05f64, n),
                proptest::collection::vec((-0.2..0.2f64, 0.9..1.1f64), n),
            )),
            seed in any::<u64>(),
        ) {
            let layout = Layout::new(layout.sensors().iter().zip(&inst)
                .map(|(s, (b, k))| s.with_instrument(*b, *k).unwrap()).collect()).unwrap();
            let Ok(proj) = Projection::new(&layout, Some(&sig)) else {
                return Err(TestCaseError::reject("ill-conditioned H"));
            };
            let n = layout.len();
            let y = &sensor_outputs(&layout, &[truth], SensorNoise::Gaussian { sigma: 0.02 }, seed)[0];
            let red = proj.reduce(y).unwrap();
            let h = h_matrix(&layout);
            let s = layout.sensors();
            let hw = DMatrix::from_fn(n, 6, |j, k| h[(j, k)] * s[j].scale() / sig[j]);
            let d = nalgebra::DVector::from_fn(n, |j, _| {
                let q = s[j].scale() * w.dot(&(s[j].quadratic_form() * w));
                (y[j] - s[j].bias() - q) / sig[j]
            });
            let x = hw.clone().svd(true, true).solve(&d, 1e-14).unwrap();
            let full = (&d - &hw * &x).norm_squared();
            let c = proj.cost(&red, &w);
            // Both are sums of squares of O(|d|) terms: 1e-9 relative to 1 + the residual.
            prop_assert!((c - full).abs() <= 1e-9 * (1.0 + full), "projected {c} full {full}");
            let m = proj.back_substitute(&red, &w).to_array();
            for k in 0..6 {
                prop_assert!((m[k] - x[k]).abs() <= 1e-9 * (1.0 + x.norm()));
            }
            // Exact data: the unit-weight elimination and the weighted projection agree at the
            // true rate (both recover the truth), to the motion's scale.
            let exact = layout.outputs(&truth);
            let e = Elimination::new(&layout).unwrap();
            let mut p = vec![0.0; n];
            e.ideal_outputs(&exact, &mut p).unwrap();
            let a = e.motion(&p, &truth.ang_rate).to_array();
            let b = proj.back_substitute(&proj.reduce(&exact).unwrap(), &truth.ang_rate).to_array();
            let scale = 1.0 + truth.accel.norm() + truth.ang_accel.norm() + truth.ang_rate.norm_squared();
            for k in 0..6 {
                prop_assert!((a[k] - b[k]).abs() <= 1e-9 * scale);
                prop_assert!((a[k] - truth.to_array()[k]).abs() <= 1e-9 * scale);
            }
        }
    }

    #[test]
    fn extreme_scales_are_errors_not_panics() {
        let layout = simgen::random_layout(10, 0.3, 2);
        for sigma in [1e-300, 1e300, f64::MIN_POSITIVE] {
            match Projection::new(&layout, Some(&[sigma; 10])) {
                Ok(p) => assert!(p.b().iter().all(|v| v.is_finite())),
                Err(e) => assert!(
                    matches!(
                        e,
                        ReconError::IllConditioned { .. } | ReconError::Numerical { .. }
                    ),
                    "{e}"
                ),
            }
        }
        let far = Layout::new(
            layout
                .sensors()
                .iter()
                .map(|s| {
                    kinematics::Sensor::new(s.name(), s.position() * 1e300, s.direction()).unwrap()
                })
                .collect(),
        );
        if let Ok(far) = far {
            // Positions near 1e300: cond(H) ~ 1e300 is refused, never a panic.
            assert!(Elimination::new(&far).is_err());
            assert!(Projection::new(&far, None).is_err());
        }
    }
}
