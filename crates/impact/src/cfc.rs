//! The SAE J211-1 channel-frequency-class (CFC) filter of Appendix C.
//!
//! A 2-pole Butterworth low-pass in the standard's difference-equation form, run forward and
//! then backward over the record so that the phase cancels (overall 4-pole, zero phase):
//!
//! ```text
//! ωd = 2π·CFC·k        k = 2.0775 (SAE J211-1) or 25/12 (ISO 6487), selectable
//! ωa = tan(ωd·T/2)     T the sample interval (s)
//! D  = 1 + √2·ωa + ωa²
//! a0 = ωa²/D,  a1 = 2·a0,  a2 = a0
//! b1 = −2(ωa² − 1)/D,  b2 = (−1 + √2·ωa − ωa²)/D
//! y[i] = a0·x[i] + a1·x[i−1] + a2·x[i−2] + b1·y[i−1] + b2·y[i−2]
//! ```
//!
//! The zero-phase gain at frequency f is `|H(e^{j2πfT})|²` ([`Coefficients::zero_phase_gain`]);
//! at `f = CFC` it is −0.23 dB, at `k·CFC` it is −6 dB.
//!
//! **Ends** (the formula does not fix them; this is the choice made here, [`Padding`]): by
//! default the record is extended at each end by its point reflection (`2·x[0] − x[k]` before the
//! start, `2·x[n−1] − x[n−1−k]` after the end) over 10 ms, the minimum SAE J211-1 recommends,
//! capped at `n − 1` samples; each pass starts from the steady state of its first padded value
//! (all past inputs and outputs equal to it), and the padding is discarded. A reflection keeps
//! the value and the slope continuous at the ends, so a record that starts at rest or in
//! motion has no start-up transient. [`Padding::Hold`] (repeat the end values) and
//! [`Padding::None`] are selectable.

use crate::error::{ImpactError, check_values, sample_interval};

/// The constant k in `ωd = 2π·CFC·k`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DesignConstant {
    /// SAE J211-1 Appendix C: k = 2.0775.
    #[default]
    SaeJ211,
    /// ISO 6487: k = 25/12 = 2.0833….
    Iso6487,
}

impl DesignConstant {
    /// The value of k.
    pub fn value(self) -> f64 {
        match self {
            DesignConstant::SaeJ211 => 2.0775,
            DesignConstant::Iso6487 => 25.0 / 12.0,
        }
    }
}

/// How the record is extended beyond its ends before filtering (the extension is discarded).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Padding {
    /// Point reflection about each end value over `duration` seconds (default 10 ms).
    Reflect {
        /// Length of the extension at each end, s.
        duration: f64,
    },
    /// The end values repeated over `duration` seconds.
    Hold {
        /// Length of the extension at each end, s.
        duration: f64,
    },
    /// No extension: each pass starts from the steady state of its first value.
    None,
}

impl Default for Padding {
    fn default() -> Self {
        Padding::Reflect { duration: 0.010 }
    }
}

/// Options of [`filter`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FilterOptions {
    /// The design constant k.
    pub constant: DesignConstant,
    /// The end handling.
    pub padding: Padding,
}

/// The channel frequency classes of SAE J211-1 with their ISO-MME filter letters.
pub const CLASSES: [(f64, char); 4] = [(1000.0, 'A'), (600.0, 'B'), (180.0, 'C'), (60.0, 'D')];

/// The ISO-MME filter letter of a class (`A` = 1000, `B` = 600, `C` = 180, `D` = 60).
pub fn letter_of(cfc: f64) -> Option<char> {
    CLASSES.iter().find(|c| c.0 == cfc).map(|c| c.1)
}

/// The class of an ISO-MME filter letter (case-insensitive).
pub fn class_of(letter: char) -> Option<f64> {
    let l = letter.to_ascii_uppercase();
    CLASSES.iter().find(|c| c.1 == l).map(|c| c.0)
}

/// Parses a CFC as the user writes it: a number (`1000`, `60`, `20`, any positive value),
/// optionally prefixed `CFC`, or an ISO-MME letter `A`–`D`.
pub fn parse_cfc(text: &str) -> Result<f64, ImpactError> {
    let s = text.trim();
    let mut chars = s.chars();
    if let (Some(c), None) = (chars.next(), chars.next())
        && c.is_ascii_alphabetic()
    {
        return class_of(c).ok_or_else(|| {
            ImpactError::bad("CFC", s, "the ISO-MME filter letters are A, B, C and D")
        });
    }
    let number = s
        .strip_prefix("CFC")
        .or_else(|| s.strip_prefix("cfc"))
        .unwrap_or(s)
        .trim();
    match number.parse::<f64>() {
        Ok(c) if c.is_finite() && c > 0.0 => Ok(c),
        _ => Err(ImpactError::bad(
            "CFC",
            s,
            "expected a positive number (1000, 600, 180, 60, …) or a letter A–D",
        )),
    }
}

/// The smallest prewarped half design frequency `wa = tan(ωd·T/2)` accepted (see
/// [`Coefficients::new`]): the difference equation's DC gain is then right to 5e-7 (measured
/// 4.9e-7 at 1e-5, 7e-9 at 1e-4). For CFC 60 that is a sample rate up to 39 MHz, for CFC 1000
/// 650 MHz.
pub const MIN_WARPED: f64 = 1e-5;

/// A frequency in Hz as text: one decimal up to 10 MHz, three significant digits and an
/// exponent beyond (a rate from an absurd time step would otherwise print 300 digits).
pub fn hz(f: f64) -> String {
    if f.abs() < 1e7 {
        format!("{f:.1}")
    } else {
        format!("{f:.3e}")
    }
}

/// The coefficients of the standard's difference equation for one class and sample interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficients {
    /// Feed-forward coefficient of `x[i]`.
    pub a0: f64,
    /// Feed-forward coefficient of `x[i−1]`.
    pub a1: f64,
    /// Feed-forward coefficient of `x[i−2]`.
    pub a2: f64,
    /// Feedback coefficient of `y[i−1]`.
    pub b1: f64,
    /// Feedback coefficient of `y[i−2]`.
    pub b2: f64,
}

impl Coefficients {
    /// The coefficients for class `cfc` at sample interval `dt` (s). Refused when the class
    /// is not positive or the design frequency `k·CFC` is not below the Nyquist frequency
    /// (`ωd·T/2 < π/2`, where `tan` is defined).
    pub fn new(cfc: f64, dt: f64, constant: DesignConstant) -> Result<Self, ImpactError> {
        if !(cfc.is_finite() && cfc > 0.0) {
            return Err(ImpactError::bad("CFC", cfc, "must be a positive number"));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ImpactError::bad(
                "sample interval",
                dt,
                "must be a positive number",
            ));
        }
        let wd = 2.0 * std::f64::consts::PI * cfc * constant.value();
        let half = wd * dt / 2.0;
        if half >= std::f64::consts::FRAC_PI_2 * (1.0 - 1e-9) {
            return Err(ImpactError::bad(
                "CFC",
                cfc,
                format!(
                    "its design frequency {:.1} Hz is not below the Nyquist frequency {} Hz \
                     of the record (sample rate {} Hz): record faster, or filter with a lower \
                     class",
                    cfc * constant.value(),
                    hz(0.5 / dt),
                    hz(1.0 / dt)
                ),
            ));
        }
        let wa = half.tan();
        if wa < MIN_WARPED {
            // Far above the class the poles are within `wa` of 1 and the coefficients
            // `b1 ≈ 2`, `b2 ≈ −1` hold them only to `ε/wa²` (the DC gain is off by 5e-7 at
            // `wa` = 1e-5, 6e-5 at 1e-6, 10 % at 1e-8; with `wa²` below the smallest double the
            // filter returns garbage).
            let limit = MIN_WARPED.atan() * 2.0 / wd;
            return Err(ImpactError::bad(
                "sample interval",
                format!("{dt:e} s"),
                format!(
                    "the sample rate {} Hz is more than {:.0} times the design frequency {:.1} Hz \
                     of CFC {}: the difference equation cannot hold a response that narrow in \
                     double precision (DC gain off by more than 1e-6); resample the record to at \
                     most {} Hz first",
                    hz(1.0 / dt),
                    1.0 / (limit * cfc * constant.value()),
                    cfc * constant.value(),
                    cfc,
                    hz(1.0 / limit)
                ),
            ));
        }
        let s2 = std::f64::consts::SQRT_2;
        let d = 1.0 + s2 * wa + wa * wa;
        let a0 = wa * wa / d;
        Ok(Self {
            a0,
            a1: 2.0 * a0,
            a2: a0,
            b1: -2.0 * (wa * wa - 1.0) / d,
            b2: (-1.0 + s2 * wa - wa * wa) / d,
        })
    }

    /// The complex response of one pass at frequency `f` (Hz), as `(re, im)`.
    fn response(&self, f: f64, dt: f64) -> (f64, f64) {
        let w = 2.0 * std::f64::consts::PI * f * dt;
        let (c1, s1) = (w.cos(), -w.sin()); // z^-1
        let (c2, s2) = ((2.0 * w).cos(), -(2.0 * w).sin()); // z^-2
        let num = (
            self.a0 + self.a1 * c1 + self.a2 * c2,
            self.a1 * s1 + self.a2 * s2,
        );
        let den = (
            1.0 - self.b1 * c1 - self.b2 * c2,
            -self.b1 * s1 - self.b2 * s2,
        );
        let dd = den.0 * den.0 + den.1 * den.1;
        (
            (num.0 * den.0 + num.1 * den.1) / dd,
            (num.1 * den.0 - num.0 * den.1) / dd,
        )
    }

    /// The gain of the forward-backward filter at frequency `f` (Hz): `|H(e^{j2πfT})|²`.
    pub fn zero_phase_gain(&self, f: f64, dt: f64) -> f64 {
        let (re, im) = self.response(f, dt);
        re * re + im * im
    }

    /// One pass of the difference equation over `x`, from the steady state of `x[0]`.
    fn pass(&self, x: &mut [f64]) {
        let Some(&first) = x.first() else { return };
        let (mut x1, mut x2, mut y1, mut y2) = (first, first, first, first);
        for v in x.iter_mut() {
            let xi = *v;
            let yi = self.a0 * xi + self.a1 * x1 + self.a2 * x2 + self.b1 * y1 + self.b2 * y2;
            x2 = x1;
            x1 = xi;
            y2 = y1;
            y1 = yi;
            *v = yi;
        }
    }
}

/// The record `x` extended by `m` samples at each end as `padding` asks.
pub fn pad(x: &[f64], m: usize, padding: Padding) -> Vec<f64> {
    let n = x.len();
    let m = m.min(n.saturating_sub(1));
    let mut out = Vec::with_capacity(n + 2 * m);
    let (first, last) = (x[0], x[n - 1]);
    let reflect = matches!(padding, Padding::Reflect { .. });
    for k in (1..=m).rev() {
        out.push(if reflect { 2.0 * first - x[k] } else { first });
    }
    out.extend_from_slice(x);
    for k in 1..=m {
        out.push(if reflect {
            2.0 * last - x[n - 1 - k]
        } else {
            last
        });
    }
    out
}

/// Number of padding samples at each end for interval `dt` (before the cap at `n − 1`).
pub fn padding_samples(padding: Padding, dt: f64) -> usize {
    match padding {
        Padding::Reflect { duration } | Padding::Hold { duration } => {
            (duration / dt - 1e-9).ceil().max(0.0) as usize
        }
        Padding::None => 0,
    }
}

/// Filters `x`, sampled at interval `dt`, with class `cfc`: forward then backward (zero phase),
/// ends as [`FilterOptions::padding`] says.
pub fn filter_uniform(
    x: &[f64],
    dt: f64,
    cfc: f64,
    opts: &FilterOptions,
) -> Result<Vec<f64>, ImpactError> {
    let c = Coefficients::new(cfc, dt, opts.constant)?;
    if let Padding::Reflect { duration } | Padding::Hold { duration } = opts.padding
        && !(duration.is_finite() && duration >= 0.0)
    {
        return Err(ImpactError::bad(
            "padding duration",
            duration,
            "must be a finite non-negative number of seconds",
        ));
    }
    check_values(x, x.len(), "the channel")?;
    if x.is_empty() {
        return Ok(Vec::new());
    }
    // A channel of magnitudes beyond 2^±512 is filtered scaled by a power of two to about 1:
    // the filter is linear, and a power of two scales every product and sum exactly (no
    // intermediate is then near overflow or subnormal), so the result is the same as
    // unscaled wherever that does not overflow, and a channel near the largest double (whose
    // padding `2x₀ − x` and overshoot would overflow to NaN) is filtered too.
    let scale = power_of_two_scale(x);
    let m = padding_samples(opts.padding, dt).min(x.len() - 1);
    let mut y = match scale {
        Some((s, _)) => pad(
            &x.iter().map(|v| v * s).collect::<Vec<_>>(),
            m,
            opts.padding,
        ),
        None => pad(x, m, opts.padding),
    };
    c.pass(&mut y);
    y.reverse();
    c.pass(&mut y);
    y.reverse();
    let mut out = y[m..m + x.len()].to_vec();
    if let Some((_, unscale)) = scale {
        for v in &mut out {
            *v *= unscale;
        }
    }
    if let Some(i) = out.iter().position(|v| !v.is_finite()) {
        return Err(ImpactError::OutOfRange {
            what: "the filtered channel",
            reason: format!(
                "sample {i} exceeds the largest double ({:e}): the filter's overshoot on a \
                 channel near it",
                f64::MAX
            ),
        });
    }
    Ok(out)
}

/// `(2^−e, 2^e)` with `2^e` about the largest magnitude of `x`, when that is beyond `2^±512`
/// (`None` otherwise: nothing to gain, and the unscaled arithmetic is the same bit for bit).
fn power_of_two_scale(x: &[f64]) -> Option<(f64, f64)> {
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if peak == 0.0 || (2f64.powi(-512)..=2f64.powi(512)).contains(&peak) {
        return None;
    }
    let e = (peak.log2().floor() as i32).clamp(-1000, 1000);
    let power = |k: i32| f64::from_bits(((1023 + k) as u64) << 52);
    Some((power(-e), power(e)))
}

/// Filters the channel `x` at times `t` (uniformly sampled) with class `cfc`.
pub fn filter(
    t: &[f64],
    x: &[f64],
    cfc: f64,
    opts: &FilterOptions,
) -> Result<Vec<f64>, ImpactError> {
    let dt = sample_interval(t)?;
    check_values(x, t.len(), "the channel")?;
    filter_uniform(x, dt, cfc, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dc_gain_is_one_and_constant_passes_unchanged() {
        let c = Coefficients::new(60.0, 1e-4, DesignConstant::SaeJ211).unwrap();
        let dc = (c.a0 + c.a1 + c.a2) / (1.0 - c.b1 - c.b2);
        assert!((dc - 1.0).abs() < 1e-12);
        let x = vec![3.5; 500];
        let y = filter_uniform(&x, 1e-4, 60.0, &FilterOptions::default()).unwrap();
        // Steady-state start: a constant stays constant to rounding.
        assert!(y.iter().all(|v| (v - 3.5).abs() < 1e-12));
    }

    #[test]
    fn letters_and_parsing() {
        assert_eq!(letter_of(180.0), Some('C'));
        assert_eq!(class_of('d'), Some(60.0));
        assert_eq!(parse_cfc("A").unwrap(), 1000.0);
        assert_eq!(parse_cfc("CFC60").unwrap(), 60.0);
        assert_eq!(parse_cfc("20").unwrap(), 20.0);
        assert!(parse_cfc("E").is_err());
        assert!(parse_cfc("-5").is_err());
        assert!(parse_cfc("nan").is_err());
    }

    #[test]
    fn refuses_a_sample_rate_beyond_double_precision() {
        // At 1e-300 s the coefficients underflowed and a ramp came out as −1, −1, −1.
        let e = filter_uniform(&[1.0, 2.0, 3.0], 1e-300, 1000.0, &FilterOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("resample the record to at most"), "{e}");
        assert!(!e.contains("0000000000"), "a rate of 300 digits: {e}");
        // Just inside the limit the filter still does its job: DC gain 1 to 1e-6 (two passes
        // of a gain within 5e-7), and a constant record stays constant to that.
        let wd = 2.0 * std::f64::consts::PI * 60.0 * DesignConstant::SaeJ211.value();
        let dt = 1.001 * 2.0 * MIN_WARPED.atan() / wd;
        let c = Coefficients::new(60.0, dt, DesignConstant::SaeJ211).unwrap();
        let dc = (c.a0 + c.a1 + c.a2) / (1.0 - c.b1 - c.b2);
        assert!((dc - 1.0).abs() < 1e-6, "{dc}");
        let y = filter_uniform(&[2.5; 300], dt, 60.0, &FilterOptions::default()).unwrap();
        assert!(y.iter().all(|v| (v / 2.5 - 1.0).abs() < 1e-6));
        assert!(Coefficients::new(60.0, dt / 1.01, DesignConstant::SaeJ211).is_err());
    }

    #[test]
    fn channels_near_the_largest_double_are_filtered_exactly_scaled() {
        // An ordinary channel, and the same times 2^1000 and 2^-1040 (near the largest double
        // and among the subnormals): the filtered channel is the ordinary one's times the same
        // power of two, bit for bit (a power of two scales every product and sum exactly),
        // where unscaled the padding 2x₀ − x and the overshoot overflowed to NaN.
        let x: Vec<f64> = (0..2000)
            .map(|i| {
                let t = i as f64 * 1e-4;
                (2.0 * std::f64::consts::PI * 300.0 * t).sin() + if i % 7 == 0 { 0.3 } else { 0.0 }
            })
            .collect();
        let opts = FilterOptions::default();
        let y = filter_uniform(&x, 1e-4, 1000.0, &opts).unwrap();
        for k in [1000, -1040] {
            let s = 2f64.powi(k);
            let xs: Vec<f64> = x.iter().map(|v| v * s).collect();
            let ys = filter_uniform(&xs, 1e-4, 1000.0, &opts).unwrap();
            let back: Vec<f64> = ys.iter().map(|v| v / s).collect();
            if k > 0 {
                assert_eq!(back, y, "scaled by 2^{k}");
            } else {
                // The subnormal inputs themselves lost digits: agreement to their precision.
                let worst = back
                    .iter()
                    .zip(&y)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(worst < 1e-6, "scaled by 2^{k}: {worst:e}");
            }
        }
        let huge: Vec<f64> = (0..200)
            .map(|i| if i % 2 == 0 { 1e308 } else { -1e308 })
            .collect();
        let y = filter_uniform(&huge, 1e-4, 1000.0, &opts).unwrap();
        let peak = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            y.iter().all(|v| v.is_finite()) && peak <= 1.5e308,
            "{peak:e}"
        );
    }

    #[test]
    fn refuses_a_class_above_nyquist() {
        let e = Coefficients::new(1000.0, 1.0 / 3000.0, DesignConstant::SaeJ211).unwrap_err();
        assert!(e.to_string().contains("Nyquist"), "{e}");
    }
}
