//! Errors of the reconstruction solvers.

/// Why a layout, a sample or an option cannot be served.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ReconError {
    /// The solver needs more sensors than the layout has.
    #[error("the {solver} solver needs at least {need} sensors, the layout has {have}")]
    TooFewSensors {
        /// Solver name.
        solver: String,
        /// Sensors needed.
        need: usize,
        /// Sensors in the layout.
        have: usize,
    },
    /// The layout has more sensors than the solvers take ([`crate::linalg::MAX_SENSORS`]).
    #[error(
        "the layout has {have} sensors, more than the {max} the solvers take: the projection \
         onto the null space of the sensitive directions is an N × N matrix ({size} at N = \
         {have}), and beyond some tens of sensors more of them only average the noise"
    )]
    TooManySensors {
        /// Sensors in the layout.
        have: usize,
        /// Most sensors taken.
        max: usize,
        /// The memory and work of the projection (`"3.2 GB, 4.0e8 multiplications a sample"`).
        size: String,
    },
    /// A matrix built from the layout has too low a rank.
    #[error("the layout's {matrix} has rank {rank} < {need}: {reason}")]
    RankDeficient {
        /// Which matrix (`H = [s c]`, the 12-column system …).
        matrix: String,
        /// Numerical rank found.
        rank: usize,
        /// Rank needed.
        need: usize,
        /// What this means for the user.
        reason: String,
    },
    /// A matrix built from the layout is too ill-conditioned to trust.
    #[error("the layout's {matrix} has condition number {cond:.3e}, above the limit {limit:.1e}")]
    IllConditioned {
        /// Which matrix.
        matrix: String,
        /// Its 2-norm condition number.
        cond: f64,
        /// The limit.
        limit: f64,
    },
    /// The layout is not the arrangement a special solver needs.
    #[error("the layout is not a {arrangement}: {reason}")]
    NotThisArrangement {
        /// The arrangement (`ballistometer`, `3-2-2-2`).
        arrangement: String,
        /// The first mismatch found.
        reason: String,
    },
    /// A sample has the wrong number of outputs.
    #[error("a sample has {got} outputs, the layout has {expected} sensors")]
    WrongLength {
        /// Sensors in the layout.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A sample or option holds NaN or infinity.
    #[error("{what} is not finite")]
    NonFinite {
        /// Which quantity.
        what: String,
    },
    /// Sample times do not increase.
    #[error("time {t} does not follow the previous sample time {previous}")]
    TimeNotIncreasing {
        /// This sample's time.
        t: f64,
        /// The previous one.
        previous: f64,
    },
    /// The equations of a sample have no real solution (noise pushed them past a fold).
    #[error("the sample at t = {t} has no real solution")]
    NoRealSolution {
        /// Sample time.
        t: f64,
    },
    /// An iterative solver did not converge at a sample.
    #[error("the {solver} solver did not converge at t = {t}: {reason}")]
    NotConverged {
        /// Solver name.
        solver: String,
        /// Sample time.
        t: f64,
        /// What failed.
        reason: String,
    },
    /// No solver of that name.
    #[error("unknown solver '{name}' (known: {known})")]
    UnknownSolver {
        /// The name asked for.
        name: String,
        /// Comma-separated known names.
        known: String,
    },
    /// An option is invalid for this solver.
    #[error("{what} = {value} is not accepted: {reason}")]
    BadOption {
        /// The option (`--noise-sigma`, `the noise level of sensor 'a1'`, …).
        what: String,
        /// The offending value, as written.
        value: String,
        /// What is allowed, or why it cannot be served.
        reason: String,
    },
    /// The time step before a sample is far above the record's running median: a dropout or a
    /// time-stamp jump, across which nothing may be integrated (see [`crate::sequence`]).
    #[error(
        "time gap: {dt:.6e} s since the previous sample at t = {previous}, {ratio:.1}× the \
         running median step {median:.6e} s (a dropout or a time-stamp jump)"
    )]
    TimeGap {
        /// This sample's time.
        t: f64,
        /// The previous sample's time.
        previous: f64,
        /// The step `t − previous`.
        dt: f64,
        /// The running median step.
        median: f64,
        /// `dt / median`.
        ratio: f64,
    },
    /// An estimator produced a non-finite value (a defect or an input far outside its range);
    /// the [`crate::Driver`] stops rather than writing it.
    #[error("the {solver} solver produced a non-finite {what} at t = {t}")]
    NonFiniteOutput {
        /// Solver name.
        solver: String,
        /// Which quantity.
        what: String,
        /// Sample time.
        t: f64,
    },
    /// A numerical routine failed on finite input (e.g. an SVD that did not converge).
    #[error("{what} failed: {reason}")]
    Numerical {
        /// Which computation.
        what: String,
        /// What the routine reported.
        reason: String,
    },
}

impl ReconError {
    /// Whether the input (layout, data, options) is at fault, as opposed to the library: the
    /// CLI exits 2 for these and 1 for the others. Data that admit no real solution or on
    /// which an iteration does not converge are input faults: the same code serves other data.
    pub fn is_input_fault(&self) -> bool {
        !matches!(self, Self::Numerical { .. } | Self::NonFiniteOutput { .. })
    }

    /// A [`ReconError::BadOption`].
    pub fn bad_option(
        what: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Self::BadOption {
            what: what.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}
