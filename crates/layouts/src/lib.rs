//! Special accelerometer arrangements (paper NLR-TP-98343 pp. 14–16, docs/notes.md §5) with closed-form
//! reconstruction solvers behind the same [`recon::Solver`] trait as the general solvers.
//!
//! Every sensor reads `p = s·σ_L + c·Ω̇ + ΩᵀMΩ` (see `kinematics`); body frame, SI units.
//!
//! # Ballistometer ([`ballistometer()`](fn@ballistometer), solver `ballistometer`)
//!
//! Nine sensors in the plane `x + y + z = Rb + ab`: the six permutations of `(0, Rb, ab)` and
//! the three midpoints, every direction pointing inward ([`presets::ballistometer_slots`], the
//! paper's numbering). With `r₁ = [0 1 −1]/√2`, `r₂ = [−1 0 1]/√2`, `r₃ = [1 −1 0]/√2`, `σ_L` and
//! `Ω̇` cancel from three combinations (eq. 24):
//!
//! ```text
//! q₁ = (p₁ + p₃ − √2 p₇)/(Rb − ab),  q₂ = (p₄ + p₆ − √2 p₈)/(Rb − ab),  q₃ = (p₂ + p₅ − √2 p₉)/(Rb − ab),
//! q_i = (r_i × Ω)² = |Ω|² − (r_i·Ω)².
//! ```
//!
//! **Ω in closed form.** The `r_i` are unit vectors at 0°, 120°, 240° in the plane normal to
//! `n = [1 1 1]/√3`. Write `Ω = v + w n` with `v = |v|(cos φ r₁ + sin φ u₂)`, `u₂ = n × r₁`.
//! Then `q_i = q̄ − B cos(2θ_i − 2φ)` with `B = |v|²/2` and `q̄ = |Ω|² − B`: the mean and the
//! second harmonic of the three numbers give `B = √(C² + S²)`, `2φ = atan2(−S, −C)` with
//! `C = ⅔(q₁ − (q₂+q₃)/2)`, `S = (q₃ − q₂)/√3`, and `w² = q̄ − B`
//! ([`ballistometer::RateBranches::solve`]). So the real solutions are exactly the four
//! `±v ± w n`: `Ω`, its negative, and its mirror image in the sensor plane and that one's negative
//! (two when `v = 0` or `w = 0`). With noise `w²` can come out negative; it is then clamped to 0.
//!
//! The quadratic `3X² − 2(Σq)X + (2Σ_{i<j}q_iq_j − Σq_i²) = 0` of docs/notes.md §5 for `X = |Ω|²` is the
//! same solution in other variables ([`ballistometer::x_roots`]): its discriminant is
//! `8Σ_{i<j}(q_i − q_j)² ≥ 0`, and since `r₁ + r₂ + r₃ = 0` forces
//! `Σ_{i<j}(r_i·Ω)²(r_j·Ω)² = (Σ(r_i·Ω)²)²/4`, the larger root is always `|Ω|²` and the smaller
//! is `w² = (n·Ω)²`; the smaller root as `X` would need `(r_i·Ω)² = (r_i·v)² − |v|² ≥ 0` for all
//! `i`, impossible unless `v = 0`. So the second `X` branch of the notes is never admissible, and
//! the ambiguity left is the sign and the mirror image.
//!
//! **Ω̇ and σ_L.** The sensors pair up along each axis (2–6 along `x`, 1–5 along `y`, 3–4 along
//! `z`), all reading `−e_k·σ(R)`. The field is affine in `R`, so for a pair with
//! `d = R_a − R_b`, midpoint `m`:
//!
//! ```text
//! Ω̇·(d × e_k) = −(p_a − p_b) − e_k·(Ω × (Ω × d)),     σ_k = −(p_a + p_b)/2 − e_k·(Ω̇ × m + Ω × (Ω × m)).
//! ```
//!
//! Written out: `Ω̇_y + Ω̇_z = (p₂ − p₆)/ab + Ω_x(Ω_y − Ω_z)`, `Ω̇_x + Ω̇_z = (p₁ − p₅)/ab +
//! Ω_y(Ω_z − Ω_x)`, `Ω̇_x + Ω̇_y = (p₄ − p₃)/ab + Ω_z(Ω_x − Ω_y)`: fixed combinations of outputs
//! plus products of `Ω`, even in `Ω` but not invariant under the mirror image. In particular
//! `n·Ω̇ = (p₁ − p₃ + p₄ − p₆ + p₂ − p₅)/(2√3 ab)` needs no `Ω` at all.
//!
//! **Branch tracking.** Every candidate gets its own `Ω̇`; the one kept is nearest to
//! `Ω_prev + dt(Ω̇_prev + Ω̇_k)/2` ([`BallistometerSolver`]).
//!
//! # 3-2-2-2 ([`three_two_two_two`], solver `3-2-2-2`)
//!
//! Padgaonkar's arrangement: a triad at the origin reading `A_k0 = σ_k`, and at `L e_m` sensors
//! along the two other axes reading `A_k@m`. For `(i, j, k)` cyclic,
//! `A_k@j − A_k0 = L(Ω̇_i + Ω_jΩ_k)` and `A_j@k − A_j0 = L(−Ω̇_i + Ω_jΩ_k)`, so `σ_L`, `Ω̇` and the
//! products `Ω_jΩ_k` are linear in the data. `Ω` itself comes from trapezoidal integration of
//! `Ω̇`, corrected each sample by the products through an iterated extended Kalman update, which
//! weights them by their conditioning: the products' Jacobian has determinant `2Ω_xΩ_yΩ_z`
//! ([`ThreeTwoSolver`]).
//!
//! # Eigen-structure (eq. 25–26)
//!
//! [`structure::reduced_quadratics`] computes the `A_ℓ` of eq. 16 from the left null space of
//! `H`. For the ballistometer every `A_ℓ` is of the family
//! `(a+b+c)I + [[a c b] [c b a] [b a c]]` (eq. 25; e.g. eq. 24's `(r₁ × Ω)²` is `a = ½, b = c = 0`)
//! with eigenvalues `2(a+b+c)` (along `n`) and `a+b+c ± √(a²+b²+c²−ab−ac−bc)` (eq. 26); for the
//! 3-2-2-2 they have zero diagonal. Both properties are linear, hence hold in every basis.
//!
//! The paper's 3-2-2-2 variant of the ballistometer (sensors 7–9 moved to the origin along the
//! axes, [`three_two_two_two_variant`]) has `H` of rank 6 but its `A_ℓ` are neither: e.g.
//! `p₁ + p₃ + p₈ + p₉ = Rb(|Ω|² + Ω_x²) − 2ab Ω_yΩ_z`. The general solvers serve it.
//!
//! # Arrangement check
//!
//! Each solver recognises its arrangement in any layout order, with any names and any sensor
//! flipped, and refuses anything else with [`recon::ReconError::NotThisArrangement`]: every
//! direction must be within [`ARRANGEMENT_TOL`] rad and every position within
//! [`ARRANGEMENT_TOL`] of the size of the nominal geometry (the dimensions are fitted).
//!
//! # Example
//! ```
//! use kinematics::{Motion, Vec3};
//! use recon::{Options, Solver};
//!
//! let layout = layouts::ballistometer(0.1, 0.03).unwrap();
//! let truth = Motion::new(
//!     Vec3::new(1.0, -2.0, 9.81),
//!     Vec3::new(3.0, 0.5, -1.0),
//!     Vec3::new(2.0, -1.0, 0.5),
//! );
//! let opts = Options::new().with_initial_rate(truth.ang_rate);
//! let mut solver = layouts::build_solver("ballistometer", &layout, &opts).unwrap().unwrap();
//! let est = solver.step(0.0, &layout.outputs(&truth)).unwrap();
//! assert!((est.motion.ang_rate - truth.ang_rate).norm() < 1e-12);
//! assert!((est.motion.ang_accel - truth.ang_accel).norm() < 1e-10);
//! assert!((est.motion.accel - truth.accel).norm() < 1e-10);
//! assert_eq!(est.branches, 4);
//! ```

pub mod ballistometer;
mod matching;
pub mod presets;
pub mod structure;
pub mod three_two;

use kinematics::Layout;
use recon::{Options, ReconError, Solver};

pub use ballistometer::{BallistometerGeometry, BallistometerSolver};
pub use matching::ARRANGEMENT_TOL;
pub use presets::{
    DEFAULT_AB, DEFAULT_ARM, DEFAULT_RB, PresetError, THREE_TWO_NAMES, ballistometer,
    three_two_two_two, three_two_two_two_variant,
};
pub use three_two::{ThreeTwoGeometry, ThreeTwoSolver};

/// The solver names of this crate.
pub const SOLVER_NAMES: [&str; 2] = ["ballistometer", "3-2-2-2"];

/// Builds the closed-form solver called `name` (`ballistometer`, `3-2-2-2`) for `layout`;
/// `None` when `name` is not a solver of this crate.
pub fn build_solver(
    name: &str,
    layout: &Layout,
    opts: &Options,
) -> Option<Result<Box<dyn Solver>, ReconError>> {
    match name {
        "ballistometer" => {
            Some(BallistometerSolver::new(layout, opts).map(|s| Box::new(s) as Box<dyn Solver>))
        }
        "3-2-2-2" => {
            Some(ThreeTwoSolver::new(layout, opts).map(|s| Box::new(s) as Box<dyn Solver>))
        }
        _ => None,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    /// A deterministic stream of numbers in [−1, 1) (xorshift; the unit tests of this crate
    /// need no RNG crate).
    pub fn numbers(seed: u64) -> impl FnMut() -> f64 {
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }
}
