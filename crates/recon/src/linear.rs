//! The `linear` solver: `N ≥ 12`, the six entries of `ΩΩᵀ` as linear unknowns.
//!
//! # The estimate
//!
//! `q_j(Ω) = Ωᵀ M_j Ω = Σ_ab M_j,ab (ΩΩᵀ)_ab` is linear in the symmetric matrix `Q = ΩΩᵀ`. With
//! `w = [Q₁₁, Q₂₂, Q₃₃, Q₁₂, Q₁₃, Q₂₃]` and `G_j = [M₁₁, M₂₂, M₃₃, 2M₁₂, 2M₁₃, 2M₂₃]` (of
//! sensor `j`), the calibrated outputs are `p = [H G] [σ_L; Ω̇; w]`: twelve linear unknowns,
//! solved by weighted least squares through the pseudo-inverse of `W^{1/2}[H G]` (set up once
//! from its SVD). `Ω` is the rank-one part of the estimate `Q̂`: `Ω = ±√λ u` for its largest
//! eigenpair `(λ, u)` (`Ω = 0` when `λ ≤ 0`). The sign is the one closest to the tracked
//! prediction `Ω_prev + Ω̇_prev·dt`; at the first sample the one closest to
//! `Options::initial_rate`, or without it (**Decision**) the one whose largest component is
//! positive. `σ_L` and `Ω̇` are then back-substituted with that `Ω` (as for every solver:
//! `H_w⁺ W^{1/2}(p − q(Ω))`).
//!
//! Exact on noise-free data, but statistically poor: `Q̂` spends six unknowns on three, and the
//! noise of `Q̂` is not shaped like `ΩΩᵀ` (docs/notes.md §4 measured about 180× the Cramér–Rao bound on
//! random 12-sensor layouts). It is the cheap non-iterative start for [`crate::ml`].
//!
//! `[H G]` is refused for `N < 12` ([`ReconError::TooFewSensors`]), and when it is rank deficient
//! ([`ReconError::RankDeficient`]); see [`system_matrix`].
//!
//! # Example
//! ```
//! use kinematics::{Motion, Vec3};
//! use recon::{Options, Solver, linear::LinearSolver};
//!
//! let layout = simgen::random_layout(12, 0.3, 5);
//! let truth = Motion::new(Vec3::new(0.0, 0.0, 9.8), Vec3::new(1.0, 2.0, 3.0),
//!                         Vec3::new(-2.0, 0.5, 1.0));
//! let opts = Options::new().with_initial_rate(truth.ang_rate);
//! let mut solver = LinearSolver::new(&layout, &opts).unwrap();
//! let est = solver.step(0.0, &layout.outputs(&truth)).unwrap();
//! assert!((est.motion.ang_rate - truth.ang_rate).norm() < 1e-9);
//! ```

use kinematics::{Layout, Mat3, Motion, Vec3};
use nalgebra::{DMatrix, SymmetricEigen};

use crate::error::ReconError;
use crate::linalg::{MAX_CONDITION, h_matrix, svd};
use crate::projection::{Projection, Reduced};
use crate::solver::{Estimate, Options, Solver};

/// The N×12 matrix `[H G]` of the module doc (unweighted): rows `[s_jᵀ, c_jᵀ, G_j]`.
pub fn system_matrix(layout: &Layout) -> DMatrix<f64> {
    let h = h_matrix(layout);
    DMatrix::from_fn(layout.len(), 12, |j, k| {
        if k < 6 {
            return h[(j, k)];
        }
        let m = layout.sensors()[j].quadratic_form();
        match k - 6 {
            0 => m[(0, 0)],
            1 => m[(1, 1)],
            2 => m[(2, 2)],
            3 => 2.0 * m[(0, 1)],
            4 => 2.0 * m[(0, 2)],
            _ => 2.0 * m[(1, 2)],
        }
    })
}

/// The linear solver (`--solver linear`).
#[derive(Clone, Debug)]
pub struct LinearSolver {
    proj: Projection,
    /// `L = (W^{1/2}[H G])⁺ W^{1/2}`, 12×N, applied to calibrated outputs.
    pinv: DMatrix<f64>,
    reduced: Reduced,
    initial: Option<Vec3>,
    prev: Option<(f64, Motion)>,
}

impl LinearSolver {
    /// Sets up the solver; `opts.noise` weights the sensors, `opts.initial_rate` fixes the sign
    /// at the first sample.
    pub fn new(layout: &Layout, opts: &Options) -> Result<Self, ReconError> {
        let n = layout.len();
        if n < 12 {
            return Err(ReconError::TooFewSensors {
                solver: "linear".into(),
                need: 12,
                have: n,
            });
        }
        opts.check(layout)?;
        // Before the SVD below, whose U is N × N.
        crate::linalg::check_sensor_count(layout)?;
        let sw: Vec<f64> = layout
            .sensors()
            .iter()
            .enumerate()
            .map(|(j, s)| s.scale().abs() / opts.noise.as_ref().map_or(1.0, |v| v[j]))
            .collect();
        let mut a = system_matrix(layout);
        for (j, w) in sw.iter().enumerate() {
            a.row_mut(j).scale_mut(*w);
        }
        let f = svd(&a, "the 12-column system [H G]")?;
        let rank = f.rank();
        if rank < 12 {
            return Err(ReconError::RankDeficient {
                matrix: "12-column system [H G]".into(),
                rank,
                need: 12,
                reason: "the layout cannot separate the six products Ω_aΩ_b from σ_L and Ω̇ \
                         linearly; use the ml or auto solver"
                    .into(),
            });
        }
        let cond = f.condition();
        if cond > MAX_CONDITION || !f.s[11].is_finite() {
            return Err(ReconError::IllConditioned {
                matrix: "12-column system [H G]".into(),
                cond,
                limit: MAX_CONDITION,
            });
        }
        let (u, s, v) = (&f.u, &f.s, &f.v);
        let pinv = DMatrix::from_fn(12, n, |r, j| {
            (0..12).map(|k| v[(r, k)] * u[(j, k)] / s[k]).sum::<f64>() * sw[j]
        });
        let proj = Projection::new(layout, opts.noise.as_deref())?;
        let reduced = proj.reduce(&vec![0.0; n])?;
        Ok(Self {
            proj,
            pinv,
            reduced,
            initial: opts.initial_rate,
            prev: None,
        })
    }

    /// The linear estimate of `ΩΩᵀ` for the raw sample `y`, and `Ω` from its rank-one part with
    /// the sign convention "largest component positive" (stateless).
    pub fn rate_estimate(&self, y: &[f64]) -> Result<(Mat3, Vec3), ReconError> {
        let r = self.proj.reduce(y)?;
        Ok(self.rank_one(&r.p))
    }

    fn rank_one(&self, p: &[f64]) -> (Mat3, Vec3) {
        let mut w = [0.0; 6];
        for (k, wk) in w.iter_mut().enumerate() {
            *wk = (0..p.len()).map(|j| self.pinv[(6 + k, j)] * p[j]).sum();
        }
        let q = Mat3::new(w[0], w[3], w[4], w[3], w[1], w[5], w[4], w[5], w[2]);
        let eig = SymmetricEigen::new(q);
        let i = eig.eigenvalues.imax();
        let lambda = eig.eigenvalues[i];
        if lambda <= 0.0 {
            return (q, Vec3::zeros());
        }
        let mut omega = eig.eigenvectors.column(i).into_owned() * lambda.sqrt();
        if omega[omega.iamax()] < 0.0 {
            omega = -omega;
        }
        (q, omega)
    }
}

impl Solver for LinearSolver {
    fn name(&self) -> &str {
        "linear"
    }

    fn step(&mut self, t: f64, y: &[f64]) -> Result<Estimate, ReconError> {
        self.proj.reduce_into(y, &mut self.reduced)?;
        let reference = match self.prev {
            Some((tp, mp)) => Some(mp.ang_rate + mp.ang_accel * (t - tp)),
            None => self.initial,
        };
        let (_, mut omega) = self.rank_one(&self.reduced.p);
        if let Some(r) = reference
            && omega.dot(&r) < 0.0
        {
            omega = -omega;
        }
        let motion = self.proj.back_substitute(&self.reduced, &omega);
        self.prev = Some((t, motion));
        Ok(Estimate {
            motion,
            branches: 2,
            separation: 2.0 * omega.norm(),
        })
    }

    fn gap(&mut self) -> bool {
        // The sign nearest the last Ω itself: Ω̇ is not integrated across the gap.
        if let Some((_, m)) = self.prev.take() {
            self.initial = Some(m.ang_rate);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kinematics::Sensor;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// Exact data: the 12-column solve and the rank-one part give the truth, with the sign
        /// of the initial rate.
        #[test]
        fn exact_data_give_the_truth(
            (layout, truth) in (12usize..=20).prop_flat_map(|n| (
                testkit::layout(n, 0.3),
                testkit::motion(10.0, 20.0, 5.0),
            ))
        ) {
            prop_assume!(truth.ang_rate.norm() > 0.5);
            let opts = Options::new().with_initial_rate(truth.ang_rate);
            let mut s = match LinearSolver::new(&layout, &opts) {
                Ok(s) => s,
                Err(ReconError::IllConditioned { .. }) => return Err(TestCaseError::reject("ill-conditioned")),
                Err(e) => return Err(TestCaseError::fail(e.to_string())),
            };
            let e = s.step(0.0, &layout.outputs(&truth)).unwrap();
            let w = truth.ang_rate.norm();
            // Rounding through a condition number ≤ 1e8 layout: generous 1e-7 relative.
            prop_assert!((e.motion.ang_rate - truth.ang_rate).norm() <= 1e-7 * w);
            let (q, _) = s.rate_estimate(&layout.outputs(&truth)).unwrap();
            let qt = truth.ang_rate * truth.ang_rate.transpose();
            prop_assert!((q - qt).norm() <= 1e-7 * (1.0 + w * w));
        }
    }

    #[test]
    fn sign_is_tracked_and_first_sign_follows_the_convention() {
        let layout = simgen::random_layout(14, 0.3, 2);
        let mut s = LinearSolver::new(&layout, &Options::default()).unwrap();
        let m = Motion::new(
            Vec3::zeros(),
            Vec3::new(0.0, 0.0, -100.0),
            Vec3::new(-1.0, 0.5, 0.2),
        );
        // No initial rate: the largest component is made positive.
        let e = s.step(0.0, &layout.outputs(&m)).unwrap();
        assert!((e.motion.ang_rate + m.ang_rate).norm() < 1e-9);
        // q is even in Ω: the mirror branch has the same Ω̇ and σ_L.
        assert!((e.motion.ang_accel - m.ang_accel).norm() < 1e-6);
        // Decelerating through zero (between k = 4 and 5) and out the other side: the prediction
        // Ω_prev + Ω̇_prev·dt keeps the sign continuous.
        let (mut w, dt) = (-m.ang_rate, 0.001);
        let acc = m.ang_rate * 230.0;
        for k in 1..20 {
            w += acc * dt;
            let mk = Motion::new(Vec3::zeros(), acc, w);
            let e = s.step(k as f64 * dt, &layout.outputs(&mk)).unwrap();
            assert!(
                (e.motion.ang_rate - w).norm() < 1e-9 * (1.0 + w.norm()),
                "k = {k}"
            );
        }
    }

    #[test]
    fn refusals_are_named() {
        let eleven = simgen::random_layout(11, 0.3, 1);
        assert!(matches!(
            LinearSolver::new(&eleven, &Options::default()),
            Err(ReconError::TooFewSensors {
                need: 12,
                have: 11,
                ..
            })
        ));
        // Six generic sensors, each twice: H has rank 6 but [H G] only rank 6 < 12.
        let six = simgen::random_layout(6, 0.3, 3);
        let twice = Layout::new(
            (0..12)
                .map(|i| {
                    let s = &six.sensors()[i % 6];
                    Sensor::new(format!("b{i}"), s.position(), s.direction()).unwrap()
                })
                .collect(),
        )
        .unwrap();
        assert!(matches!(
            LinearSolver::new(&twice, &Options::default()),
            Err(ReconError::RankDeficient {
                rank: 6,
                need: 12,
                ..
            })
        ));
        let twelve = simgen::random_layout(12, 0.3, 1);
        let mut s = LinearSolver::new(&twelve, &Options::default()).unwrap();
        assert!(matches!(
            s.step(0.0, &[1.0; 3]),
            Err(ReconError::WrongLength { .. })
        ));
        // The time check lives in the driver.
        let mut d = crate::Driver::new(crate::PerSample::new(Box::new(s)), 12);
        let mut out = Vec::new();
        d.push(0.0, &[1.0; 12], &mut out).unwrap();
        assert!(matches!(
            d.push(-1.0, &[1.0; 12], &mut out),
            Err(ReconError::TimeNotIncreasing { .. })
        ));
    }
}
