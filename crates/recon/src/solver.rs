//! The interface every reconstruction solver implements, in `recon` and in `layouts`.

use std::str::FromStr;

use kinematics::{Layout, Motion, Vec3};

use crate::error::ReconError;

/// Options common to every solver, fixed when the solver is built for a layout. Built with
/// [`Options::new`] and the `with_*` methods (more fields may come, so the struct cannot be
/// written as a literal outside this crate); checked once by [`Options::check`].
///
/// ```
/// use kinematics::Vec3;
/// let opts = recon::Options::new()
///     .with_initial_rate(Vec3::new(1.0, 0.0, 0.0))
///     .with_noise(vec![0.01; 9]);
/// assert!(opts.check(&simgen::random_layout(9, 0.3, 1)).is_ok());
/// assert!(opts.check(&simgen::random_layout(10, 0.3, 1)).is_err()); // 9 levels for 10 sensors
/// ```
#[derive(Clone, Debug, Default, PartialEq)]
#[non_exhaustive]
pub struct Options {
    /// `Ω` at the first sample (rad/s): fixes the sign and the branch. Without it the first
    /// sample's branch is chosen by the documented rule of the solver.
    pub initial_rate: Option<Vec3>,
    /// Per-sensor 1-σ noise (m/s², layout order), for weighting and for the Cramér–Rao bound.
    pub noise: Option<Vec<f64>>,
    /// Spectral density `q` of the white angular jerk of the recursive estimators' process
    /// model (rad²/s⁵); `None` lets the estimator choose it from the record.
    pub jerk: Option<f64>,
    /// Run on the calling thread alone: no helper thread for the recursive estimators' tuning
    /// (for a caller that already keeps every core busy, e.g. a batch of files).
    pub serial: bool,
}

impl Options {
    /// No initial rate, no noise levels, no jerk density.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets (or clears) the initial rate.
    pub fn with_initial_rate(mut self, rate: impl Into<Option<Vec3>>) -> Self {
        self.initial_rate = rate.into();
        self
    }

    /// Sets (or clears) the per-sensor noise levels.
    pub fn with_noise(mut self, noise: impl Into<Option<Vec<f64>>>) -> Self {
        self.noise = noise.into();
        self
    }

    /// Sets (or clears) the jerk spectral density.
    pub fn with_jerk(mut self, jerk: impl Into<Option<f64>>) -> Self {
        self.jerk = jerk.into();
        self
    }

    /// Sets whether the estimator runs on the calling thread alone ([`Options::serial`]).
    pub fn with_serial(mut self, serial: bool) -> Self {
        self.serial = serial;
        self
    }

    /// The one check of the options against `layout`, shared by every solver: a finite initial
    /// rate, one finite positive noise level per sensor (a level weights its sensor by `1/σ²`,
    /// so zero is refused), a finite positive jerk density.
    pub fn check(&self, layout: &Layout) -> Result<(), ReconError> {
        if let Some(w) = self.initial_rate
            && !w.iter().all(|v| v.is_finite())
        {
            return Err(ReconError::NonFinite {
                what: "the initial rate".into(),
            });
        }
        if let Some(sigma) = &self.noise {
            check_noise(layout, sigma)?;
        }
        if let Some(q) = self.jerk
            && !(q.is_finite() && q > 0.0)
        {
            return Err(ReconError::bad_option(
                "the jerk spectral density",
                q,
                "it must be a finite positive number (rad²/s⁵)",
            ));
        }
        Ok(())
    }

    /// The largest per-sensor noise level (0 without noise levels).
    pub fn max_noise(&self) -> f64 {
        self.noise
            .as_ref()
            .map_or(0.0, |s| s.iter().copied().fold(0.0, f64::max))
    }
}

/// The one rule for per-sensor noise levels: one per sensor, each finite and positive (a level
/// weights its sensor by `1/σ²`, so zero is refused).
pub fn check_noise(layout: &Layout, sigma: &[f64]) -> Result<(), ReconError> {
    if sigma.len() != layout.len() {
        return Err(ReconError::bad_option(
            "the noise levels",
            format!("{} values", sigma.len()),
            format!("the layout has {} sensors, one level each", layout.len()),
        ));
    }
    for (s, v) in layout.sensors().iter().zip(sigma) {
        if !(v.is_finite() && *v > 0.0) {
            return Err(ReconError::bad_option(
                format!("the noise level of sensor '{}'", s.name()),
                v,
                "a noise level must be a finite positive number (m/s²)",
            ));
        }
    }
    Ok(())
}

/// The general solvers of this crate, by name ([`FromStr`], [`SolverKind::name`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SolverKind {
    /// Every branch plus a Newton solve from the prediction, tracked, ML-refined for N ≥ 10.
    Auto,
    /// Every branch from the pencil of conics, tracked.
    Pencil,
    /// The paper's planar decomposition.
    Vreeburg,
    /// Maximum likelihood by variable projection, tracked from the previous sample.
    Ml,
    /// The six products `Ω_aΩ_b` as linear unknowns (N ≥ 12).
    Linear,
}

impl SolverKind {
    /// Every kind, the default first.
    pub const ALL: [SolverKind; 5] = [
        SolverKind::Auto,
        SolverKind::Pencil,
        SolverKind::Vreeburg,
        SolverKind::Ml,
        SolverKind::Linear,
    ];

    /// The name by which `--solver` selects it.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Auto => "auto",
            SolverKind::Pencil => "pencil",
            SolverKind::Vreeburg => "vreeburg",
            SolverKind::Ml => "ml",
            SolverKind::Linear => "linear",
        }
    }

    /// The known names, comma-separated (for messages).
    pub fn known() -> String {
        Self::ALL.map(Self::name).join(", ")
    }
}

impl std::fmt::Display for SolverKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SolverKind {
    type Err = ReconError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| ReconError::UnknownSolver {
                name: s.into(),
                known: Self::known(),
            })
    }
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
    /// bias and scale of the layout are removed by the solver). The caller guarantees what the
    /// [`crate::Driver`] checks (a finite time above the previous one, one finite value per
    /// sensor); drive a solver through [`crate::PerSample`] and the `Driver` to have it checked.
    fn step(&mut self, t: f64, y: &[f64]) -> Result<Estimate, ReconError>;

    /// The record was interrupted before the next sample (a dropout or a time-stamp jump, see
    /// [`crate::sequence`]): nothing may be integrated across it. A solver that can re-acquire
    /// forgets its history except the last `Ω`, re-acquires at the next sample from the
    /// branch nearest that `Ω`, and returns `true`; the default returns `false`, and the driver
    /// then refuses the record at that sample.
    fn gap(&mut self) -> bool {
        false
    }
}
