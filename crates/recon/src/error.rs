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
    #[error("time {t_} does not follow the previous sample time {previous_}", t_ = Num(*.t), previous_ = Num(*.previous))]
    TimeNotIncreasing {
        /// This sample's time.
        t: f64,
        /// The previous one.
        previous: f64,
    },
    /// The equations of a sample have no real solution (noise pushed them past a fold).
    #[error("the sample at t = {t_} has no real solution", t_ = Num(*.t))]
    NoRealSolution {
        /// Sample time.
        t: f64,
    },
    /// An iterative solver did not converge at a sample.
    #[error("the {solver} solver did not converge at t = {t_}: {reason}", t_ = Num(*.t))]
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
        "time gap: {dt:.6e} s since the previous sample at t = {previous_}, {ratio:.1}× the \
         running median step {median:.6e} s (a dropout or a time-stamp jump)", previous_ = Num(*.previous)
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
    /// The step between two samples is outside what any accelerometer record has (see
    /// [`crate::sequence`], rule 3): time stamps in another unit, or corrupt.
    #[error(
        "the step of {dt_} s from t = {previous_} to t = {t_} is outside [{min:e}, {max:e}] s \
         (a sample rate above 1 GHz, or decades between samples: are the times in seconds?)", t_ = Num(*.t),
        previous_ = Num(*.previous), dt_ = Num(*.dt)
    )]
    ImplausibleStep {
        /// This sample's time.
        t: f64,
        /// The previous sample's time.
        previous: f64,
        /// The step `t − previous`.
        dt: f64,
        /// The shortest step accepted.
        min: f64,
        /// The longest step accepted.
        max: f64,
    },
    /// An output stands for an acceleration no accelerometer gives (see [`crate::sequence`],
    /// rule 4): a corrupt value, or a layout whose scale or bias does not fit the data.
    #[error(
        "output {sensor} of the sample at t = {t_} is {value_}: with the layout's bias and scale \
         that is an acceleration beyond ±{limit:e} m/s², which no accelerometer reads", t_ = Num(*.t), value_ = Num(*.value)
    )]
    ImplausibleReading {
        /// Sensor, counted from 1 in layout order.
        sensor: usize,
        /// Sample time.
        t: f64,
        /// The output as given.
        value: f64,
        /// The bound on the acceleration, m/s².
        limit: f64,
    },
    /// An estimator produced a non-finite value (a defect or an input far outside its range);
    /// the [`crate::Driver`] stops rather than writing it.
    #[error("the {solver} solver produced a non-finite {what} at t = {t_}", t_ = Num(*.t))]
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

/// A number as a message shows it: plainly in [1e-4, 1e15) (and zero), in scientific
/// notation beyond (Rust's plain notation writes every digit of 1e300).
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a == 0.0 || (1e-4..1e15).contains(&a) || !a.is_finite() {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}
