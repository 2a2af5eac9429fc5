//! Reconstruction of `σ_L`, `Ω̇` and `Ω` at every sample from the outputs of a known layout of
//! N ≥ 9 uni-axial accelerometers (NLR-TP-98343 pp. 11–14; docs/notes.md §4).
//!
//! # The math
//! Sensor `j` at `R_j` with unit direction `s_j` reads `p_j = s_j·σ_L + c_j·Ω̇ + Ωᵀ M_j Ω` with
//! `c_j = R_j × s_j` and `M_j = ½(s_j R_jᵀ + R_j s_jᵀ) − (s_j·R_j) I` (crate `kinematics`).
//! Stacked: `p = H [σ_L; Ω̇] + q(Ω)`, `H_j = [s_jᵀ c_jᵀ]` (eq. 15).
//!
//! - **Elimination** ([`projection`], once per layout): the SVD of the (weighted) `H` gives
//!   `K`, an orthonormal basis of its left null space, and `Kᵀ p = Kᵀ q(Ω)` is the set of
//!   `N − 6` quadratic equations `Ωᵀ A_ℓ Ω = P_ℓ`, `A_ℓ = Σ_j K_jℓ M_j`, `P_ℓ = K_ℓᵀ p`
//!   (eq. 16): [`Elimination`] with unit weights, [`Projection`] weighted by the noise levels. A
//!   layout whose `H` has rank < 6 or a condition number above [`MAX_CONDITION`] is refused with
//!   the reason.
//! - **Every branch** ([`Pencil`]): the equations are even, so `±Ω` always solve them together.
//!   For N = 9 there are up to 8 real solutions. With `Ω = ρu`, `|u| = 1`, two combinations of
//!   the equations free of `P` are conics in `u`; a degenerate member of their pencil (a root of a
//!   cubic) splits into two lines, each line meets another member in at most two points, and
//!   `ρ² > 0` follows from any equation. Every candidate is polished by Gauss–Newton on all
//!   `N − 6` equations. For N > 9 the conics come from three well-conditioned combinations.
//! - **Tracking** ([`track`]): from `Ω` at the first sample, the candidate kept at each sample is
//!   the one nearest `Ω_prev + dt (Ω̇_prev + Ω̇_k)/2`, with each candidate's own back-substituted
//!   `Ω̇_k`; close branches are detected and the prediction carried through them; a candidate the
//!   dynamics rule out is never taken.
//! - **Back-substitution**: `[σ_L; Ω̇] = H⁺ (p − q(Ω))` ([`Elimination::back_substitute`]).
//!
//! # Module graph
//! `error`, `solver` (the per-sample [`Solver`], [`Options`], [`SolverKind`]) and `linalg` (`H`,
//! the scale-aware fallible SVD, the one rank rule, [`MAX_CONDITION`]) are the ground floor;
//! `projection` stands on `linalg`; `quadratic`, `pencil`, `track` below the solvers; `crb`,
//! `ml`, `linear`, `auto`, `vreeburg` on top; `sequence` (the record-level [`Estimator`] and its
//! [`Driver`]) knows only [`Solver`]. No module imports one above it, and none imports through
//! the re-exports of this file.
//!
//! # Solvers
//! Every solver implements [`Solver`], is named by a [`SolverKind`] (`"ml".parse()`) and is
//! built with [`build_kind`] or [`build_solver`], or as a sequence [`Estimator`] with
//! [`build_estimator`], driven over a record by a [`Driver`] (time checks, gaps, finite
//! outputs: [`sequence`]):
//! `auto` (default: all branches plus a Newton solve from the prediction, tracked),
//! `pencil` (all branches from the pencil alone, tracked), `vreeburg` (the paper's planar
//! decomposition, eq. 17–23, faithful, with its weaknesses measured in
//! `docs/reconstruction.md`), and `ml`, `linear` from the noise part of the crate. Units are SI
//! (m, m/s², rad/s, rad/s²); all vectors are in the body frame of the layout. Instrument bias
//! and scale of the layout are removed before solving. What is not covered here: noise
//! weighting (see [`ml`]) and the special closed-form arrangements (crate `layouts`).
//!
//! # Example
//! ```
//! use kinematics::{Motion, Vec3};
//! use recon::{Options, Solver, build_solver};
//!
//! let layout = simgen::random_layout(9, 0.3, 7);
//! let truth = Motion::new(
//!     Vec3::new(1.0, -2.0, 9.81),
//!     Vec3::new(0.5, 0.2, -1.0),
//!     Vec3::new(2.0, -1.0, 3.0),
//! );
//! let opts = Options::new().with_initial_rate(truth.ang_rate);
//! let mut solver = build_solver("auto", &layout, &opts).unwrap();
//! let est = solver.step(0.0, &layout.outputs(&truth)).unwrap();
//! assert!((est.motion.ang_rate - truth.ang_rate).norm() < 1e-9);
//! assert!((est.motion.ang_accel - truth.ang_accel).norm() < 1e-8);
//! assert!(est.branches >= 2 && est.branches % 2 == 0); // ±Ω at least
//! ```

mod auto;
pub mod class;
mod error;
pub mod kalman;
pub mod linalg;
pub mod pencil;
pub mod projection;
pub mod quadratic;
pub mod sequence;
mod solver;
pub mod track;
pub mod vreeburg;

pub mod crb;
pub mod linear;
pub mod ml;

pub use auto::{AutoSolver, PencilSolver};
pub use error::{Num, ReconError};
pub use linalg::MAX_CONDITION;
pub use pencil::{Branch, Pencil};
pub use projection::{Elimination, Projection, Reduced};
pub use sequence::{Driver, Estimator, Output, PerSample};
pub use solver::{Estimate, Options, Solver, SolverKind, check_noise};
pub use vreeburg::VreeburgSolver;

use kinematics::Layout;

/// The names [`build_solver`] knows, the default first (the names of [`SolverKind::ALL`]).
pub const SOLVER_NAMES: [&str; 5] = ["auto", "pencil", "vreeburg", "ml", "linear"];

/// Builds the per-sample solver of `kind` for `layout`; the constructor does the per-layout
/// work and refuses a layout it cannot serve.
pub fn build_kind(
    kind: SolverKind,
    layout: &Layout,
    opts: &Options,
) -> Result<Box<dyn Solver>, ReconError> {
    opts.check(layout)?;
    Ok(match kind {
        SolverKind::Auto => Box::new(AutoSolver::new(layout, opts)?),
        SolverKind::Pencil => Box::new(PencilSolver::new(layout, opts)?),
        SolverKind::Vreeburg => Box::new(VreeburgSolver::new(layout, opts)?),
        SolverKind::Ml => Box::new(ml::MlSolver::new(layout, opts)?),
        SolverKind::Linear => Box::new(linear::LinearSolver::new(layout, opts)?),
    })
}

/// Builds the solver called `name` for `layout` (see [`SolverKind`]'s names).
pub fn build_solver(
    name: &str,
    layout: &Layout,
    opts: &Options,
) -> Result<Box<dyn Solver>, ReconError> {
    build_kind(name.parse()?, layout, opts)
}

/// Builds the solver of `kind` for `layout` as a sequence [`Estimator`], to be fed through a
/// [`Driver`].
pub fn build_estimator(
    kind: SolverKind,
    layout: &Layout,
    opts: &Options,
) -> Result<Box<dyn Estimator>, ReconError> {
    Ok(Box::new(PerSample::new(build_kind(kind, layout, opts)?)))
}
