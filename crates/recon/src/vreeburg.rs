//! `vreeburg`: the paper's planar decomposition (NLR-TP-98343 eq. 17–23), implemented as
//! printed, with the paper's remedy for redundant layouts. It is kept to be compared, not
//! because it is best: `docs/reconstruction.md` gives its measured share of exact samples.
//!
//! # The method
//! 1. **Planar decomposition** (eq. 17–19), once per layout: for each `A_ℓ` with eigenvalues
//!    `λ₁ ≤ λ₂ ≤ λ₃`, the shift `γ = λ₂ − λ₁ − λ₃` makes the middle eigenvalue of `A + γI` half
//!    its trace, so `A + γI = ½({R}{s} + {s}{R})` for some `R`, `s`: the plane of `(R, s)` is
//!    spanned by the extreme eigenvectors, its normal `n` is the middle one, and
//!    `s·R = −(λ₂ + γ)`.
//! 2. **Pairs** (eq. 20–22): for equations `i`, `j`, `u₂` is the intersection line of their
//!    planes, `u₁ = u₂ × n_i`, `v₁ = u₂ × n_j`. In the basis `(u₁, u₂)` of plane `i`,
//!    `R = R₁u₁ + R₂u₂`, `s = s₁u₁ + s₂u₂`, `z₁ = R₁/R₂`, `z₂ = s₁/s₂`, `b = R₂s₂`, and with
//!    `Ω = Ω ω`, `|ω| = 1`, `X = u₁·ω`, `Z = u₂·ω`, equation `i` reads
//!    `(P_i + γ_i Ω²)/(bΩ²) + 1 + z₁z₂ = z₁z₂X² + (z₁+z₂)XZ + Z²`, a quadratic in `X` whose root
//!    is chosen by a sign; likewise `Y = v₁·ω` from equation `j`. `X`, `Y` and `Z` fix `ω`
//!    (eq. 22), and `|ω| = 1` is a scalar equation for `Z`, solved iteratively.
//!    **Decision**: the printed eq. 21 has `P − γΩ²`; with the paper's own eq. 19
//!    (`ΩᵀAΩ = ½Ω(…)Ω − γΩ²`) the sign is `P + γΩ²`, which is what is implemented.
//! 3. **Magnitude** (eq. 23): three pairs give `ω` along three intersection lines; `|ω| = 1`
//!    is the scalar equation for `Ω`, solved by a secant iteration.
//! 4. **Signs**: every `±` is set at each sample to the root nearest the start of the sample's
//!    iteration (the paper: "if one starts from a given initial condition Ω₀, all signs can be
//!    initialized correctly"). **Decision**: the paper gives no starting value; the iteration
//!    starts from the second-order prediction `Ω_prev + dt (3Ω̇_prev − Ω̇_prev2)/2` (for equal
//!    steps; starting from `Ω_prev` itself failed to converge on
//!    most samples of a kHz record that starts at rest).
//! 5. **Remedy** (N ≥ 10; the paper used ℓ = 5 at N = 11): with more than three equations,
//!    at each sample the three pairs whose smaller discriminant is largest are used.
//!    **Decision**: a pair is skipped when its line is within 0.1 (sine) of being coplanar with
//!    the ones already chosen, which the paper does not address.
//!
//! Implementation choices beyond the paper: a discriminant that turns negative inside an
//! iteration is clamped to zero; when the previous `|Ω|` is below 1e-6 rad/s (the iteration
//! divides by `Ω²`) the start is the `pencil` branch nearest the prediction. A sample whose
//! iterations do not converge is an error ([`ReconError::NotConverged`]), not a guess; so is a
//! root of eq. 23 that does not solve eq. 16 (residual above `EQ16_TOL`): eq. 23 is one scalar
//! condition on three components and also holds where the three pairs' directions disagree
//! (such roots were returned, up to 1.6 rad/s off, before issue 12).
//!
//! # Where the method breaks (issue 12)
//! For a given `|Ω|`, eq. 22 solves the two quadrics of a pair with the unit sphere; that
//! system's Jacobian `[A_i ω, A_j ω, ω]` is singular on a cone of directions fixed by the
//! layout (on random 9-sensor layouts 25–41 % of directions have a normalised determinant
//! below 0.03, against 4–14 % for eq. 16 itself). There the two roots for `u₂·ω` merge,
//! `u₂·ω(Ω)` turns back, and the iteration on `|Ω|` finds no root on one side. The paper's
//! continuation from a known `Ω₀` only anticipates zero discriminants of eq. 21. Tested in
//! `tests/it/solvers.rs` (`vreeburg_stops_where_a_pair_system_is_singular_on_the_papers_motion`).

use kinematics::{Layout, Mat3, Motion, Vec3};
use nalgebra::SymmetricEigen;

use crate::error::ReconError;
use crate::pencil::{Branch, Pencil};
use crate::projection::Elimination;
use crate::solver::{Estimate, Options, Solver};
use crate::track::Tracker;

/// Below this `|Ω|` (rad/s) the iteration, which divides by `Ω²`, is not started from the
/// previous solution.
const NEAR_REST: f64 = 1e-6;

/// Largest residual of eq. 16, relative to `max ‖A_ℓ‖·max(|Ω|, 1 rad/s)²`, accepted at a root
/// of eq. 23. At a spurious root the pairs' directions differ by a finite angle δ and the
/// residual is of order δ (such results were 0.005–1.6 rad/s off on the paper's motion, at
/// |Ω| of 2–16 rad/s); a result exact in the sense of the tests (Ω within 1e-6 of
/// max(|Ω|, 1 rad/s)) leaves at most about 2e-6. The check costs exact samples after a refused
/// one (its successor is predicted from further back): −8.6 points at N = 16 in the share
/// table, at most 0.1 elsewhere; the same with 1e-8 and with Ω² as the scale.
const EQ16_TOL: f64 = 1e-6;

#[derive(Clone, Copy, Debug)]
struct Plane {
    gamma: f64,
    normal: Vec3,
    shifted: Mat3,
    mid: f64,
}

/// The coefficients of one equation in the paper's variables along a pair's line.
#[derive(Clone, Copy, Debug)]
struct Quad {
    /// `z₁z₂`.
    zz: f64,
    /// `z₁ + z₂`.
    zs: f64,
    /// `b = R₂ s₂`.
    b: f64,
    gamma: f64,
}

impl Quad {
    fn new(plane: &Plane, u1: &Vec3, u2: &Vec3) -> Self {
        let m = plane.shifted;
        let g11 = u1.dot(&(m * u1)) - plane.mid;
        let g12 = u1.dot(&(m * u2));
        let g22 = u2.dot(&(m * u2)) - plane.mid;
        Self {
            zz: g11 / g22,
            zs: 2.0 * g12 / g22,
            b: g22,
            gamma: plane.gamma,
        }
    }
    /// The right-hand side `1 + z₁z₂ + (P + γΩ²)/(bΩ²)`.
    fn rhs(&self, p: f64, w2: f64) -> f64 {
        1.0 + self.zz + (p + self.gamma * w2) / (self.b * w2)
    }
    /// The paper's discriminant `(z₁ − z₂)²Z² + 4z₁z₂·rhs`.
    fn disc(&self, z: f64, rhs: f64) -> f64 {
        (self.zs * self.zs - 4.0 * self.zz) * z * z + 4.0 * self.zz * rhs
    }
    /// The root `(−(z₁+z₂)Z + σ√disc)/(2z₁z₂)` (evaluated without cancellation), with a
    /// negative discriminant clamped to zero.
    fn root(&self, z: f64, rhs: f64, sign: f64) -> f64 {
        let sq = self.disc(z, rhs).max(0.0).sqrt();
        let bz = self.zs * z;
        let c = z * z - rhs;
        let s = if bz >= 0.0 { 1.0 } else { -1.0 };
        let q = -0.5 * (bz + s * sq);
        // q/zz is the root with σ = −s, c/q the one with σ = s.
        if sign == -s {
            if self.zz != 0.0 {
                q / self.zz
            } else {
                f64::INFINITY
            }
        } else if q != 0.0 {
            c / q
        } else {
            // Double root at zero.
            0.0
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct Pair {
    i: usize,
    j: usize,
    line: Vec3,
    u1: Vec3,
    v1: Vec3,
    ni: Vec3,
    qi: Quad,
    qj: Quad,
}

impl Pair {
    /// `ω` from `X`, `Y`, `Z` (eq. 22): in-plane part `X u₁ + β n_i` with `v₁·ω = Y`.
    fn omega(&self, x: f64, y: f64, z: f64) -> Vec3 {
        let beta = (y - x * self.v1.dot(&self.u1)) / self.v1.dot(&self.ni);
        self.u1 * x + self.ni * beta + self.line * z
    }

    /// Signs of the `X` and `Y` roots nearest the previous direction `w_prev`.
    fn signs(&self, p: &[f64], w2: f64, w_prev: &Vec3) -> (f64, f64) {
        let z = self.line.dot(w_prev);
        let pick = |q: &Quad, pl: f64, target: f64| {
            let rhs = q.rhs(pl, w2);
            let a = q.root(z, rhs, 1.0);
            let b = q.root(z, rhs, -1.0);
            if (a - target).abs() <= (b - target).abs() {
                1.0
            } else {
                -1.0
            }
        };
        (
            pick(&self.qi, p[self.i], self.u1.dot(w_prev)),
            pick(&self.qj, p[self.j], self.v1.dot(w_prev)),
        )
    }

    /// The smaller of the two discriminants at the previous direction.
    fn score(&self, p: &[f64], w2: f64, w_prev: &Vec3) -> f64 {
        let z = self.line.dot(w_prev);
        let di = self.qi.disc(z, self.qi.rhs(p[self.i], w2));
        let dj = self.qj.disc(z, self.qj.rhs(p[self.j], w2));
        di.min(dj)
    }

    /// `g(Z) = |ω(Z)|² − 1` for given signs.
    fn g(&self, p: &[f64], w2: f64, signs: (f64, f64), z: f64) -> f64 {
        let x = self.qi.root(z, self.qi.rhs(p[self.i], w2), signs.0);
        let y = self.qj.root(z, self.qj.rhs(p[self.j], w2), signs.1);
        self.omega(x, y, z).norm_squared() - 1.0
    }

    /// Solves `g(Z) = 0` by the secant method from `z0`.
    fn solve_z(&self, p: &[f64], w2: f64, signs: (f64, f64), z0: f64) -> Option<f64> {
        secant(|z| self.g(p, w2, signs, z), z0, z0 + 1e-4, 1e-15, 60)
    }
}

/// The secant method on `f` from `x0`, `x1`; `None` without convergence.
fn secant(f: impl Fn(f64) -> f64, mut x0: f64, mut x1: f64, tol: f64, iters: usize) -> Option<f64> {
    let mut f0 = f(x0);
    let mut f1 = f(x1);
    for _ in 0..iters {
        if !(f0.is_finite() && f1.is_finite()) {
            return None;
        }
        if f1 == 0.0 {
            return Some(x1);
        }
        let den = f1 - f0;
        if den == 0.0 {
            return (f1.abs() < 1e-12).then_some(x1);
        }
        let x2 = x1 - f1 * (x1 - x0) / den;
        if !x2.is_finite() {
            return None;
        }
        if (x2 - x1).abs() <= tol * x2.abs().max(1.0) {
            return Some(x2);
        }
        (x0, f0) = (x1, f1);
        x1 = x2;
        f1 = f(x1);
    }
    None
}

/// The paper's planar-decomposition solver.
#[derive(Clone, Debug)]
pub struct VreeburgSolver {
    elim: Elimination,
    pencil: Pencil,
    pairs: Vec<Pair>,
    initial_rate: Option<Vec3>,
    prev: Option<(f64, Motion)>,
    before: Option<(f64, Motion)>,
    p: Vec<f64>,
    big_p: Vec<f64>,
    branches: Vec<Branch>,
}

impl VreeburgSolver {
    /// Builds the planar decompositions and the pairs for `layout` (N ≥ 9).
    pub fn new(layout: &Layout, opts: &Options) -> Result<Self, ReconError> {
        if layout.len() < 9 {
            return Err(ReconError::TooFewSensors {
                solver: "vreeburg".into(),
                need: 9,
                have: layout.len(),
            });
        }
        opts.check(layout)?;
        crate::class::require_rate_resolved(layout, "vreeburg")?;
        let elim = Elimination::new(layout)?;
        let pencil = Pencil::new(&elim)?;
        let planes: Vec<Plane> = elim
            .a()
            .iter()
            .map(|a| {
                let eig = SymmetricEigen::new(*a);
                let mut idx = [0usize, 1, 2];
                idx.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
                let l = idx.map(|i| eig.eigenvalues[i]);
                let gamma = l[1] - l[0] - l[2];
                Plane {
                    gamma,
                    normal: eig.eigenvectors.column(idx[1]).into(),
                    shifted: a + Mat3::identity() * gamma,
                    mid: l[1] + gamma,
                }
            })
            .collect();
        let m = planes.len();
        let mut pairs = Vec::new();
        for i in 0..m {
            for j in i + 1..m {
                let (ni, nj) = (planes[i].normal, planes[j].normal);
                let line = ni.cross(&nj);
                // Planes closer than about 1e-6 rad share no well-defined line.
                if line.norm() < 1e-6 {
                    continue;
                }
                let line = line.normalize();
                let u1 = line.cross(&ni).normalize();
                let v1 = line.cross(&nj).normalize();
                pairs.push(Pair {
                    i,
                    j,
                    line,
                    u1,
                    v1,
                    ni,
                    qi: Quad::new(&planes[i], &u1, &line),
                    qj: Quad::new(&planes[j], &v1, &line),
                });
            }
        }
        if m == 3 {
            // The paper's three pairs (1,2), (2,3), (3,1), in that cyclic order.
            pairs.sort_by_key(|p| match (p.i, p.j) {
                (0, 1) => 0,
                (1, 2) => 1,
                _ => 2,
            });
        }
        if pairs.len() < 3 {
            return Err(ReconError::RankDeficient {
                matrix: "the planes of the planar decomposition".into(),
                rank: pairs.len(),
                need: 3,
                reason: "the planes of the A_ℓ do not intersect in three distinct lines".into(),
            });
        }
        Ok(Self {
            p: vec![0.0; elim.sensors()],
            big_p: vec![0.0; m],
            elim,
            pencil,
            pairs,
            initial_rate: opts.initial_rate,
            prev: None,
            before: None,
            branches: Vec::new(),
        })
    }

    /// Chooses three pairs: the fixed three for N = 9, else by the largest discriminants.
    fn choose_pairs(&self, w2: f64, w_prev: &Vec3) -> Option<[usize; 3]> {
        if self.pairs.len() == 3 {
            return Some([0, 1, 2]);
        }
        let mut order: Vec<(usize, f64)> = self
            .pairs
            .iter()
            .enumerate()
            .map(|(k, pr)| (k, pr.score(&self.big_p, w2, w_prev)))
            .collect();
        order.sort_by(|a, b| b.1.total_cmp(&a.1));
        let mut chosen: Vec<usize> = Vec::with_capacity(3);
        for (k, _) in order {
            let d = self.pairs[k].line;
            let ok = match chosen.len() {
                0 => true,
                1 => d.cross(&self.pairs[chosen[0]].line).norm() >= 0.1,
                _ => {
                    let (a, b) = (self.pairs[chosen[0]].line, self.pairs[chosen[1]].line);
                    d.dot(&a.cross(&b)).abs() >= 0.1 * a.cross(&b).norm()
                }
            };
            if ok {
                chosen.push(k);
                if chosen.len() == 3 {
                    return Some([chosen[0], chosen[1], chosen[2]]);
                }
            }
        }
        None
    }

    /// The iteration of eq. 22–23 from the direction/magnitude `start`.
    fn iterate(&self, t: f64, start: Vec3) -> Result<Vec3, ReconError> {
        let fail = |reason: &str| ReconError::NotConverged {
            solver: "vreeburg".into(),
            t,
            reason: reason.into(),
        };
        let w0 = start.norm();
        let dir = start / w0;
        let triple = self
            .choose_pairs(w0 * w0, &dir)
            .ok_or_else(|| fail("no three pairs with non-coplanar lines"))?;
        let pairs = triple.map(|k| self.pairs[k]);
        let signs = pairs.map(|pr| pr.signs(&self.big_p, w0 * w0, &dir));
        let lines = pairs.map(|pr| pr.line);
        let det = lines[0].dot(&lines[1].cross(&lines[2]));
        let zs0 = lines.map(|d| d.dot(&dir));
        // ω from the three components (eq. 23), for magnitude w.
        let omega_at = |w: f64| -> Option<Vec3> {
            let w2 = w * w;
            let mut z = [0.0; 3];
            for k in 0..3 {
                z[k] = pairs[k].solve_z(&self.big_p, w2, signs[k], zs0[k])?;
            }
            Some(
                (lines[1].cross(&lines[2]) * z[0]
                    + lines[2].cross(&lines[0]) * z[1]
                    + lines[0].cross(&lines[1]) * z[2])
                    / det,
            )
        };
        let h = |w: f64| omega_at(w).map_or(f64::NAN, |o| o.norm_squared() - 1.0);
        let w = secant(h, w0, w0 * (1.0 + 1e-6), 1e-15, 80)
            .ok_or_else(|| fail("the iteration on |Ω| did not converge"))?;
        let o = omega_at(w).ok_or_else(|| fail("the iteration on a component did not converge"))?;
        // A clamped discriminant at the solution means there is no real root of that form.
        for (k, pr) in pairs.iter().enumerate() {
            let z = lines[k].dot(&o);
            let di = pr.qi.disc(z, pr.qi.rhs(self.big_p[pr.i], w * w));
            let dj = pr.qj.disc(z, pr.qj.rhs(self.big_p[pr.j], w * w));
            let tol = 1e-9 * (pr.qi.zs.powi(2) + pr.qj.zs.powi(2) + 1.0);
            if di < -tol || dj < -tol {
                return Err(fail("a discriminant is negative at the solution"));
            }
        }
        let out = o.normalize() * w.abs();
        if !out.iter().all(|v| v.is_finite()) {
            return Err(fail("the iteration produced a non-finite rate"));
        }
        // Eq. 23 is one scalar condition on three components: it also holds where the three
        // pairs' directions disagree. Such a root does not solve eq. 16 and is refused.
        let a = self.elim.a();
        // Relative to ‖A‖·max(|Ω|, 1)², the scale of "exact" (1e-6 of max(|Ω|, 1 rad/s)): an
        // error δ in Ω leaves a residual of about 2‖A‖|Ω|δ.
        let scale = a.iter().map(|m| m.norm()).fold(0.0, f64::max) * w.abs().max(1.0).powi(2);
        let worst = a
            .iter()
            .zip(&self.big_p)
            .map(|(m, &p)| (out.dot(&(m * out)) - p).abs())
            .fold(0.0, f64::max);
        if worst > EQ16_TOL * scale {
            return Err(fail(
                "the root of eq. 23 does not solve eq. 16 (the pairs' directions disagree)",
            ));
        }
        Ok(out)
    }
}

impl Solver for VreeburgSolver {
    fn name(&self) -> &str {
        "vreeburg"
    }

    fn step(&mut self, t: f64, y: &[f64]) -> Result<Estimate, ReconError> {
        self.elim.ideal_outputs(y, &mut self.p)?;
        self.elim.project(&self.p, &mut self.big_p);
        let start = match self.prev {
            Some((tp, m)) => {
                // Second-order (Adams–Bashforth) prediction when two samples are known.
                let slope = match self.before {
                    Some((tb, b)) => {
                        let r = (t - tp) / (tp - tb);
                        m.ang_accel * (1.0 + r / 2.0) - b.ang_accel * (r / 2.0)
                    }
                    None => m.ang_accel,
                };
                let predicted = m.ang_rate + slope * (t - tp);
                (m.ang_rate.norm() >= NEAR_REST)
                    .then_some(predicted)
                    .ok_or(predicted)
            }
            None => self.initial_rate.ok_or(Vec3::zeros()),
        };
        let omega = if self.big_p.iter().all(|&v| v == 0.0) {
            Vec3::zeros()
        } else {
            let start = match start {
                Ok(w) if w.norm() >= NEAR_REST => w,
                // Near rest or without an initial rate: the pencil branch chosen by the
                // tracker's rule (nearest the prediction, or the first-sample rule).
                other => {
                    let target = other.err().or(self.initial_rate);
                    self.pencil.branches(
                        self.elim.a(),
                        &self.big_p,
                        &[],
                        crate::auto::norm(&self.p),
                        0.0,
                        &mut self.branches,
                    );
                    if self.branches.is_empty() {
                        return Err(ReconError::NoRealSolution { t });
                    }
                    let cands: Vec<Motion> = self
                        .branches
                        .iter()
                        .map(|b| self.elim.motion(&self.p, &b.omega))
                        .collect();
                    let mut tr = Tracker::new(target.filter(|w| w.norm() > 0.0));
                    let (m, _) = tr.choose(t, &cands, |w| self.elim.motion(&self.p, w))?;
                    m.ang_rate
                }
            };
            if start.norm() < NEAR_REST {
                start
            } else {
                self.iterate(t, start)?
            }
        };
        let motion = self.elim.motion(&self.p, &omega);
        self.before = self.prev;
        self.prev = Some((t, motion));
        Ok(Estimate {
            motion,
            branches: 1,
            separation: f64::INFINITY,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_relations_hold_at_the_true_rate() {
        let layout = simgen::random_layout(9, 0.3, 100);
        let w = Vec3::new(2.0, -3.0, 1.5);
        let truth = Motion::new(Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.3, -0.2, 0.1), w);
        let mut s = VreeburgSolver::new(&layout, &Options::default()).unwrap();
        let y = layout.outputs(&truth);
        s.elim.ideal_outputs(&y, &mut s.p).unwrap();
        s.elim.project(&s.p.clone(), &mut s.big_p);
        let w2 = w.norm_squared();
        let dir = w / w.norm();
        for pr in &s.pairs {
            let (x, z) = (pr.u1.dot(&dir), pr.line.dot(&dir));
            let y = pr.v1.dot(&dir);
            let rhs = pr.qi.rhs(s.big_p[pr.i], w2);
            let lhs = pr.qi.zz * x * x + pr.qi.zs * x * z + z * z;
            assert!(
                (lhs - rhs).abs() < 1e-9 * rhs.abs().max(1.0),
                "eq. 21: {lhs} vs {rhs}"
            );
            let sg = pr.signs(&s.big_p, w2, &dir);
            assert!((pr.qi.root(z, rhs, sg.0) - x).abs() < 1e-9, "X root");
            let rhsj = pr.qj.rhs(s.big_p[pr.j], w2);
            assert!((pr.qj.root(z, rhsj, sg.1) - y).abs() < 1e-9, "Y root");
            assert!((pr.omega(x, y, z) - dir).norm() < 1e-12, "eq. 22");
            assert!(pr.g(&s.big_p, w2, sg, z).abs() < 1e-9);
        }
        let got = s.iterate(0.0, w * 1.01).unwrap();
        assert!((got - w).norm() < 1e-9 * w.norm(), "{got} vs {w}");
    }
}
