//! The interface every reconstruction solver implements, in `recon` and in `layouts`.

use kinematics::{Motion, Vec3};

use crate::ReconError;

/// Options common to every solver, fixed when the solver is built for a layout.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Options {
    /// `Ω` at the first sample (rad/s): fixes the sign and the branch. Without it the first
    /// sample's branch is chosen by the documented rule of the solver.
    pub initial_rate: Option<Vec3>,
    /// Per-sensor 1-σ noise (m/s², layout order), for weighting and for the Cramér–Rao bound.
    pub noise: Option<Vec<f64>>,
}

/// The result of one sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// The estimated `(σ_L, Ω̇, Ω)`.
    pub motion: Motion,
    /// Number of real branches (solutions `Ω`, counting `±Ω` separately) the solver saw; 1 for a
    /// solver that sees only its own.
    pub branches: usize,
    /// Distance (rad/s) from the chosen `Ω` to the nearest other branch; infinity when there is
    /// none.
    pub separation: f64,
}

/// A reconstruction solver, built once per layout (the constructor does the per-layout work
/// and refuses layouts it cannot serve), then stepped sample by sample in time order. A solver
/// may carry state from one sample to the next (the tracked branch, the integral of `Ω̇`).
pub trait Solver: Send {
    /// The name by which `--solver` selects it.
    fn name(&self) -> &str;

    /// Reconstructs the sample at time `t` from the raw outputs `y` (layout order; instrument
    /// bias and scale of the layout are removed by the solver).
    fn step(&mut self, t: f64, y: &[f64]) -> Result<Estimate, ReconError>;
}
