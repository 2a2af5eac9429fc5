//! The error type of the crate: bad records, bad options and bad ISO-MME files, each with the
//! numbers or the place that make it actionable.

/// Errors of filtering, criteria and ISO-MME reading or writing.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImpactError {
    /// A record has too few samples for the computation.
    #[error("{what} needs at least {needed} samples, got {got}")]
    TooShort {
        /// What was asked.
        what: &'static str,
        /// Samples needed.
        needed: usize,
        /// Samples given.
        got: usize,
    },
    /// Two arrays that must have one entry per sample differ in length.
    #[error("{what}: {got} values for {expected} samples")]
    WrongLength {
        /// Which array.
        what: &'static str,
        /// Number of samples.
        expected: usize,
        /// Number of values.
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what} is not finite at sample {index}")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
        /// 0-based sample index.
        index: usize,
    },
    /// Sample times do not strictly increase.
    #[error("time {t} at sample {index} does not increase (previous {previous})")]
    TimeNotIncreasing {
        /// 0-based sample index.
        index: usize,
        /// The time.
        t: f64,
        /// The time before it.
        previous: f64,
    },
    /// The record is not uniformly sampled (the CFC filter and DAMAGE need one interval).
    #[error(
        "the record is not uniformly sampled: interval {interval} s at sample {index} against \
         the mean {mean} s (more than {tolerance:e} relative)"
    )]
    NotUniform {
        /// 0-based index of the sample ending the odd interval.
        index: usize,
        /// That interval, s.
        interval: f64,
        /// The mean interval, s.
        mean: f64,
        /// The relative tolerance.
        tolerance: f64,
    },
    /// A result does not fit in a double (a channel near the largest finite value).
    #[error("{what}: {reason}")]
    OutOfRange {
        /// Which result.
        what: &'static str,
        /// Why, with the numbers.
        reason: String,
    },
    /// An option or parameter is out of its range.
    #[error("{what} = {value}: {reason}")]
    BadOption {
        /// Which option.
        what: &'static str,
        /// Its value, as text.
        value: String,
        /// Why it is refused.
        reason: String,
    },
    /// An ISO-MME file is malformed.
    #[error("{path}{}: {message}", at_line(*line))]
    IsoMme {
        /// The file.
        path: String,
        /// 1-based line (0 when the file as a whole is at fault).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A file cannot be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

fn at_line(line: usize) -> String {
    if line == 0 {
        String::new()
    } else {
        format!(", line {line}")
    }
}

impl ImpactError {
    pub(crate) fn bad(what: &'static str, value: impl ToString, reason: impl Into<String>) -> Self {
        Self::BadOption {
            what,
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// Checks that `t` has at least `needed` finite, strictly increasing times.
pub(crate) fn check_times(t: &[f64], what: &'static str, needed: usize) -> Result<(), ImpactError> {
    if t.len() < needed {
        return Err(ImpactError::TooShort {
            what,
            needed,
            got: t.len(),
        });
    }
    for (i, &ti) in t.iter().enumerate() {
        if !ti.is_finite() {
            return Err(ImpactError::NonFinite {
                what: "the sample time",
                index: i,
            });
        }
        if i > 0 && ti <= t[i - 1] {
            return Err(ImpactError::TimeNotIncreasing {
                index: i,
                t: ti,
                previous: t[i - 1],
            });
        }
    }
    Ok(())
}

/// Checks that `values` has one finite entry per sample.
pub(crate) fn check_values(
    values: &[f64],
    samples: usize,
    what: &'static str,
) -> Result<(), ImpactError> {
    if values.len() != samples {
        return Err(ImpactError::WrongLength {
            what,
            expected: samples,
            got: values.len(),
        });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ImpactError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Relative tolerance on the sample interval of a "uniformly sampled" record: times read back
/// from text with 17 significant digits, or computed as `i·dt`, differ from the grid by a few
/// ulps; a real acquisition with jitter above one part per million is refused by name.
pub const UNIFORM_TOLERANCE: f64 = 1e-6;

/// The sample interval of a uniformly sampled record (the mean interval), after checking that
/// every interval is within [`UNIFORM_TOLERANCE`] of it.
pub fn sample_interval(t: &[f64]) -> Result<f64, ImpactError> {
    check_times(t, "a sampled record", 2)?;
    let n = t.len();
    let mean = (t[n - 1] - t[0]) / (n - 1) as f64;
    for i in 1..n {
        let d = t[i] - t[i - 1];
        if (d - mean).abs() > UNIFORM_TOLERANCE * mean {
            return Err(ImpactError::NotUniform {
                index: i,
                interval: d,
                mean,
                tolerance: UNIFORM_TOLERANCE,
            });
        }
    }
    Ok(mean)
}
