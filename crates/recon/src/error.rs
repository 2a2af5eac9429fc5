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
    #[error("{0}")]
    BadOption(String),
}
