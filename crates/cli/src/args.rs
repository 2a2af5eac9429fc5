//! Parsers for flag values shared by several commands.

use kinematics::Vec3;

/// Parses `X,Y,Z` (three finite numbers, negative components allowed) into a vector.
pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected three comma-separated numbers X,Y,Z, got '{s}'"
        ));
    }
    let mut v = [0.0; 3];
    for (slot, p) in v.iter_mut().zip(&parts) {
        *slot = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("'{p}' in '{s}' is not a finite number"))?;
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

/// Parses an initial rate `X,Y,Z` (rad/s) for the reconstructing commands: three finite
/// numbers whose squared norm `|Ω|²` is finite too. The estimators square the rate (the
/// centripetal terms `ΩᵀMΩ`, the state's covariance): from about 1.34e154 rad/s that square
/// overflows, and `reconstruct` had then dropped the rate without a word, on either route, the
/// sign included (`1e308,0,0` and `-1e308,0,0` gave the same motion).
pub fn parse_initial_rate(s: &str) -> Result<Vec3, String> {
    let w = parse_vec3(s)?;
    if w.norm_squared().is_finite() {
        return Ok(w);
    }
    Err(format!(
        "too large a rate: its square |Ω|² overflows the doubles, so no estimator can start \
         from it (Ω is in rad/s; |Ω| must be below {:.2e})",
        f64::MAX.sqrt()
    ))
}

/// Parses a finite number of either sign (a time).
pub fn parse_finite(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("'{s}' is not a finite number")),
    }
}

/// Parses a non-negative finite number (a noise level, a length).
pub fn parse_nonneg(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(x),
        _ => Err(format!("'{s}' is not a finite non-negative number")),
    }
}

/// Parses a strictly positive finite number (a time step, a dimension).
pub fn parse_positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("'{s}' is not a finite positive number")),
    }
}

/// Parses a sample count: a whole number of at least 1.
pub fn parse_count(s: &str) -> Result<usize, String> {
    let t = s.trim();
    match t.parse::<i64>() {
        Ok(n) if n >= 1 => usize::try_from(n).map_err(|_| format!("{n} is too large a count")),
        Ok(n) => Err(format!("the number of samples must be at least 1, got {n}")),
        Err(_) if !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()) => {
            Err(format!("{t} is too large a count (at most {})", i64::MAX))
        }
        Err(_) => Err(format!("'{s}' is not a whole number")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vec3_parses_negative_and_rejects_garbage() {
        assert_eq!(parse_vec3("-1, 2,3e0").unwrap(), Vec3::new(-1.0, 2.0, 3.0));
        assert!(parse_vec3("1,2").is_err());
        assert!(parse_vec3("1,2,nan").is_err());
        assert!(parse_count("-5").unwrap_err().contains("at least 1"));
        let e = parse_initial_rate("1e308,0,0").unwrap_err();
        assert!(e.starts_with("too large a rate: its square"), "{e}");
        assert!(parse_initial_rate("0,-1e200,0").is_err());
        // 1e154 in each component: |Ω|² = 3e308 overflows; 7e153 each does not.
        assert!(parse_initial_rate("1e154,1e154,1e154").is_err());
        assert_eq!(
            parse_initial_rate("7e153,-7e153,7e153").unwrap(),
            Vec3::new(7e153, -7e153, 7e153)
        );
        assert!(parse_initial_rate("1,nan,0").is_err());
    }
}

/// The data-file flag of every command that reads sensor data (`reconstruct`, `calibrate`,
/// `calibrate-array`, `evaluate`), flattened into its arguments.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct DataColumns {
    /// Read a data file with columns that name no layout sensor (a logger's sample index, a
    /// temperature), ignoring them, instead of refusing it.
    #[arg(long)]
    pub ignore_extra_columns: bool,
}

impl DataColumns {
    /// How the data file's columns must match the layout.
    pub fn matching(self) -> formats::DataMatch {
        formats::DataMatch {
            allow_extra: self.ignore_extra_columns,
        }
    }
}
