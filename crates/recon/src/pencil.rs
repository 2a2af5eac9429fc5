//! Every real branch of `Ωᵀ A_ℓ Ω = P_ℓ` (docs/notes.md §4): a pencil of conics on three
//! well-conditioned combinations of the equations, then Gauss–Newton on all `N − 6` of them.

use kinematics::{Mat3, Vec3};
use nalgebra::DMatrix;

use crate::error::ReconError;
use crate::projection::Elimination;
use crate::quadratic::{Polished, intersect_three, polish};

/// Relative residual below which a polished point counts as an exact root of all equations:
/// polishing reaches ~1e-15 of the scale on exact data, so 1e-9 leaves six digits of room for
/// rounding near double roots while rejecting every genuine non-root of the overdetermined
/// system.
const EXACT_RESIDUAL: f64 = 1e-9;
/// Rounding of `P = Kᵀ p` relative to `‖p‖`: a few thousand ulps, far above the ~N ulps of
/// the projection itself, far below any rate that matters (`δΩ ≈ √(δP/‖A‖)` near rest).
const ROUNDING: f64 = 1e-12;
/// Two polished roots closer than this (relative to their size) are the same branch: distinct
/// roots closer than that cannot be told apart at double precision near a double root anyway.
const SAME_BRANCH: f64 = 1e-7;
/// Gauss–Newton steps per polish; quadratic convergence needs 3–6, linear convergence at a
/// double root uses the rest.
const POLISH_STEPS: usize = 30;

/// One real branch: a solution `Ω` of the projected equations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Branch {
    /// The angular rate of this branch, rad/s.
    pub omega: Vec3,
    /// Residual norm of all `N − 6` equations at `omega`.
    pub residual: f64,
}

/// The per-layout part of the pencil solver: three orthonormal combinations of the `A_ℓ`.
///
/// For `N = 9` the three equations are only rotated and scaled (same solutions). For `N > 9`
/// the combinations are the three leading left singular vectors of the `(N−6)×6` matrix whose
/// rows are the `A_ℓ` as vectors (Frobenius-isometric), so the three combined matrices are
/// mutually orthogonal and as far from dependent as the layout allows. Every root of all the
/// equations is a root of the three combinations; the extra roots of the combinations are
/// removed by polishing on all equations and keeping only exact roots.
#[derive(Clone, Debug)]
pub struct Pencil {
    /// Rows: combination weights over the `N − 6` equations, divided by their singular value.
    t: [Vec<f64>; 3],
    b: [Mat3; 3],
}

fn vech(a: &Mat3) -> [f64; 6] {
    let r = std::f64::consts::SQRT_2;
    [
        a[(0, 0)],
        a[(1, 1)],
        a[(2, 2)],
        r * a[(0, 1)],
        r * a[(0, 2)],
        r * a[(1, 2)],
    ]
}

impl Pencil {
    /// The combinations for the layout of `elim`; refuses a layout whose `A_ℓ` span fewer than
    /// three independent quadratic forms (then `Ω` is not determined by the data).
    pub fn new(elim: &Elimination) -> Result<Self, ReconError> {
        let a = elim.a();
        let m = a.len();
        if m < 3 {
            return Err(ReconError::TooFewSensors {
                solver: "pencil".into(),
                need: 9,
                have: elim.sensors(),
            });
        }
        let g = DMatrix::from_fn(m, 6, |l, c| vech(&a[l])[c]);
        let svd = g.svd(true, false);
        let u = svd.u.as_ref().expect("requested");
        let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
        order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
        let sv: Vec<f64> = order.iter().map(|&i| svd.singular_values[i]).collect();
        // The third form must carry at least 1e-10 of the first: below that the equations
        // cannot pin down Ω beyond a curve of solutions.
        if sv.len() < 3 || sv[2] <= 1e-10 * sv[0] {
            let rank = sv.iter().filter(|&&s| s > 1e-10 * sv[0]).count();
            return Err(ReconError::RankDeficient {
                matrix: "stack of the quadratic forms A_ℓ of the projected equations".into(),
                rank,
                need: 3,
                reason: "the layout's quadratic terms do not determine Ω (Ω is then known \
                         only up to a curve of solutions)"
                    .into(),
            });
        }
        let mut t: [Vec<f64>; 3] = Default::default();
        let mut b = [Mat3::zeros(); 3];
        for i in 0..3 {
            let col = order[i];
            t[i] = (0..m).map(|l| u[(l, col)] / sv[i]).collect();
            for l in 0..m {
                b[i] += a[l] * t[i][l];
            }
        }
        Ok(Self { t, b })
    }

    /// The three combined matrices.
    pub fn combined(&self) -> &[Mat3; 3] {
        &self.b
    }

    /// Every real branch for the projected data `big_p = Kᵀ p`, into `out` (cleared first):
    /// the pencil's candidates and the extra `seeds` (e.g. a predicted `Ω` and its negative)
    /// are polished on all equations and merged. A branch is kept when its residual is below
    /// `1e-9` of the equations' scale, plus `1e-12 data_scale` (the rounding of `P = Kᵀp` for
    /// outputs of size `data_scale = ‖p‖`), plus `noise_tol` (an absolute residual allowed by
    /// noise);
    /// when none qualifies, the least-squares points (residual within twice the smallest) are
    /// kept instead, so noisy data near a fold still yield their closest branch.
    pub fn branches(
        &self,
        a: &[Mat3],
        big_p: &[f64],
        seeds: &[Vec3],
        data_scale: f64,
        noise_tol: f64,
        out: &mut Vec<Branch>,
    ) {
        out.clear();
        let q = [0, 1, 2].map(|i| self.t[i].iter().zip(big_p).map(|(t, p)| t * p).sum());
        // Ω = 0 is a candidate too: it solves the equations when P vanishes to rounding, and
        // the pencil, being homogeneous, cannot see it.
        let mut polished: Vec<Polished> = intersect_three(&self.b, &q)
            .into_iter()
            .chain(seeds.iter().copied())
            .chain(std::iter::once(Vec3::zeros()))
            .filter(|w| w.iter().all(|v| v.is_finite()))
            .map(|w| polish(a, big_p, w, POLISH_STEPS))
            .filter(|p| p.omega.iter().all(|v| v.is_finite()))
            .collect();
        if polished.is_empty() {
            return;
        }
        let tol = |p: &Polished| EXACT_RESIDUAL * p.scale + ROUNDING * data_scale + noise_tol;
        let any_exact = polished.iter().any(|p| p.residual <= tol(p));
        let best = polished
            .iter()
            .map(|p| p.residual)
            .fold(f64::INFINITY, f64::min);
        polished.retain(|p| {
            if any_exact {
                p.residual <= tol(p)
            } else {
                p.residual <= 2.0 * best + EXACT_RESIDUAL * p.scale
            }
        });
        polished.sort_by(|x, y| x.residual.total_cmp(&y.residual));
        for p in polished {
            let same = out.iter().any(|b| {
                (b.omega - p.omega).norm()
                    <= SAME_BRANCH * b.omega.norm().max(p.omega.norm()) + f64::MIN_POSITIVE
            });
            if !same {
                out.push(Branch {
                    omega: p.omega,
                    residual: p.residual,
                });
            }
        }
    }
}
