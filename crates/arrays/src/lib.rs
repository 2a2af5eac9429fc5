//! Real accelerometer arrays: device import, triaxial units, array calibration (gains,
//! biases, positions, per-unit sampling times) and evaluation against a rate reference.
//!
//! # The math
//! Axis `j` of unit `u` at `r_u` with gain row `g_j = k_j s_j` and bias `b_j` reads
//! `y_j = g_j·[σ_L + Ω̇×r_u + Ω×(Ω×r_u)](t + δ_u(n)) + b_j`: the field of the rigid body at
//! the instant the unit actually sampled, `δ_u(n)` after the host's time stamp `t_n`.
//!
//! - **Static calibration** ([`statics`]): held still the field is one specific force `f_k`
//!   per pose with `|f_k| = g`; per axis `g_j` and `b_j` by alternating least squares, the
//!   common rotation (gauge) fixed by Procrustes onto the nominal directions.
//! - **Timing** ([`timing`]): to first order `y_j ≈ g_j·[σ_L + Ω̇×r_u + Ω×Ω×r_u] + δ_u·g_j·
//!   [σ̇_L + Ω̈×r_u] + δ_u·d/dt[g_j·Ω×Ω×r_u] + b_j`; `σ̇_L` and `Ω̈` are six more per-sample
//!   nuisances eliminated like `σ_L` and `Ω̇` (the columns `δ_u s_j`, `δ_u c_j` join `H`), and
//!   the last term uses `Ω̇` of the previous iterate. `δ_u(n) = mean_v a_v(n) − a_u(n)` with
//!   the sawtooth age `a_u(n) = T·frac(φ_u + s_u n)` of [`layout::ClockModel`]; the beats,
//!   phases and the period are estimated from the accelerometers alone.
//! - **Dynamic fit** ([`dynamic`]): with a rate reference, the units' positions, small
//!   rotations of their axes on top of the static gain rows (`s_j → exp([θ_u]×) s_j`, mean
//!   `θ_u` zero: with the positions and the reference turned together they change no output),
//!   the reference's rotation and a common delay, every sample's nuisances projected out.
//! - **Clocks by least squares** ([`clocks`]): a second route to the clocks, with the timing
//!   rates from central differences (exact on smooth simulated motion).
//! - **Reconstruction** ([`estimator`]): the default estimator of `engine` (the RTS smoother)
//!   decides the sign of `Ω` from the dynamics, with its noise and jerk density taken from the
//!   record's fast samples; the per-sample model (timing-aware with offsets) gives the value.
//! - **Evaluation** ([`evaluate`]): error statistics against a reference rate whose frame
//!   rotation and delay may be fitted, to first order with the accelerometers' `Ω̇`.
//!
//! # Example
//! ```
//! use arrays::layout::ClockModel;
//! // A 1-kHz clock read every 16 ms that gains 0.01 cycle per host sample.
//! let c = ClockModel { period: 1e-3, beat: 0.01, phase: 0.3 };
//! assert!((c.age(0.0) - 0.3e-3).abs() < 1e-15);
//! assert!((c.age(80.0) - 0.1e-3).abs() < 1e-12); // frac(0.3 + 0.8) = 0.1
//! ```

pub mod calibrate;
pub mod clocks;
pub mod dynamic;
pub mod estimator;
pub mod evaluate;
pub mod import;
pub mod layout;
mod lsq;
pub mod mimu;
pub mod selfcal;
#[cfg(any(test, feature = "sim"))]
pub mod sim;
pub mod statics;
pub mod timing;

/// Errors of the array crate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArrayError {
    /// A file could not be read or written, or is malformed.
    #[error(transparent)]
    Format(#[from] formats::FormatError),
    /// The reconstruction refused the layout or a sample.
    #[error(transparent)]
    Recon(#[from] recon::ReconError),
    /// The input cannot serve the request (too short, wrong shape).
    #[error("{0}")]
    Input(String),
    /// The data do not determine what was asked (named).
    #[error("{0}")]
    Degenerate(String),
}
