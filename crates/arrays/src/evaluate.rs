//! Evaluation of reconstructed `Ω` against a reference rate (a gyroscope), and the reference
//! file.
//!
//! # Statistics
//! Over the samples at or after `from`, with the reference's `saturated` flag clear:
//! the median and 90 % point of `|Ω̂ − Ω_ref|` on samples with `|Ω_ref| > fast` (default
//! 5 rad/s), the median relative error there, the share of those samples with
//! `Ω̂·Ω_ref > 0` (sign agreement), and the median over all evaluated samples.
//!
//! # The reference's frame and delay
//! A gyroscope's axes and its sampling instant differ slightly from the accelerometers'.
//! Optionally (3 + 1 parameters) `Ω_ref ↦ R Ω_ref + τ Ω̂̇`: a small rotation `R = exp([θ]×)`
//! and a delay `τ` applied to first order with the accelerometers' own `Ω̇` (shifting a
//! 62.5-Hz gyro by interpolation is poor: its content reaches past Nyquist). Fitted by
//! Gauss–Newton on the fast samples, with samples beyond 5 × the median error left out of
//! the fit (sign flips), and printed.
//!
//! # The Cramér–Rao bound
//! With per-sensor noise measured in the stillest window of the record, `recon::crb` at the
//! reference rate of each fast sample (of the model without timing nuisances: a lower bound).

use std::io::{Read, Write};
use std::path::Path;

use formats::{FormatError, fmt_f64};
use kinematics::{Mat3, Vec3};

use crate::ArrayError;

/// A reference rate per sample.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Reference {
    /// Times, s.
    pub t: Vec<f64>,
    /// Rate, rad/s (array frame).
    pub rate: Vec<Vec3>,
    /// Possibly saturated samples (left out of every statistic).
    pub saturated: Vec<bool>,
}

/// Writes a reference CSV: `t,ang_rate_x,ang_rate_y,ang_rate_z,saturated`.
pub fn write_reference(out: &mut impl Write, r: &Reference) -> std::io::Result<()> {
    writeln!(out, "t,ang_rate_x,ang_rate_y,ang_rate_z,saturated")?;
    for i in 0..r.t.len() {
        let w = r.rate[i];
        writeln!(
            out,
            "{},{},{},{},{}",
            fmt_f64(r.t[i]),
            fmt_f64(w.x),
            fmt_f64(w.y),
            fmt_f64(w.z),
            u8::from(r.saturated[i])
        )?;
    }
    Ok(())
}

/// The columns of a reference CSV that must be there.
pub const REFERENCE_COLUMNS: [&str; 4] = ["t", "ang_rate_x", "ang_rate_y", "ang_rate_z"];

/// Reads a reference CSV (columns by name; `saturated` optional, 0 or 1; further columns
/// ignored), with the rules and messages of every gyrofree file (`formats::CsvTable`).
pub fn read_reference(path: impl AsRef<Path>) -> Result<Reference, FormatError> {
    from_table(formats::CsvTable::open(path)?)
}

/// Parses a reference CSV from `source`; `name` names it in errors.
pub fn parse_reference(source: impl Read, name: &str) -> Result<Reference, FormatError> {
    from_table(formats::CsvTable::new(source, name)?)
}

fn from_table<R: Read>(mut table: formats::CsvTable<R>) -> Result<Reference, FormatError> {
    let mut idx = [0; 4];
    for (k, c) in REFERENCE_COLUMNS.iter().enumerate() {
        let unit = if k == 0 { "seconds" } else { "rad/s" };
        idx[k] = table.require(c, "reference", Some(unit))?;
    }
    // A `Saturated` or `saturated (0/1)` column read as no column would put saturated samples
    // into every statistic.
    let sat = table.optional("saturated", None)?;
    let mut r = Reference::default();
    let mut last = None;
    while table.next_row()? {
        r.t.push(table.time(idx[0], &mut last)?);
        r.rate.push(Vec3::new(
            table.number(idx[1])?,
            table.number(idx[2])?,
            table.number(idx[3])?,
        ));
        r.saturated.push(match sat {
            Some(k) => match table.text(k)? {
                "0" => false,
                "1" => true,
                other => {
                    return Err(
                        table.cell_error(k, format!("'{}' is not 0 or 1", formats::excerpt(other)))
                    );
                }
            },
            None => false,
        });
    }
    if r.t.is_empty() {
        return Err(table.file_error("the reference has no samples"));
    }
    Ok(r)
}

/// Two files of one recording whose median time steps differ by this factor or more are
/// refused as read on different time scales: a gyroscope sampled at another rate than the
/// accelerometers differs by a factor of about 16 at most in practice (62.5 Hz against 1 kHz),
/// a time unit slipped by 1000 (milliseconds) or 10⁶ (microseconds); 100 lies between.
pub const TIME_BASE_RATIO: f64 = 100.0;

/// The median step of increasing times `t` (`None` for fewer than two).
fn median_step(t: &[f64]) -> Option<f64> {
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if steps.is_empty() {
        return None;
    }
    steps.sort_by(f64::total_cmp);
    Some(steps[steps.len() / 2])
}

/// `x` to four significant digits, for a message.
fn short(x: f64) -> String {
    fmt_f64(format!("{x:.3e}").parse().unwrap_or(x))
}

/// Whether the times `other` of the `what` (`"reference"`) can be read against the data's
/// `data`: both in seconds on one clock. `Err` with the sentence saying why not when their
/// ranges do not overlap, or (for a file sampled like the data, `sparse` false) when their
/// median steps differ by [`TIME_BASE_RATIO`] or more, or (for a table of a few rows, `sparse`)
/// when its span exceeds the data's by that factor: milliseconds read as seconds.
pub fn check_time_base(
    what: &str,
    other: &[f64],
    data: &[f64],
    sparse: bool,
) -> Result<(), String> {
    let (Some(&o0), Some(&o1), Some(&d0), Some(&d1)) =
        (other.first(), other.last(), data.first(), data.last())
    else {
        return Ok(());
    };
    let ms = "gyrofree reads t in seconds in both files (if one of them holds milliseconds, \
              divide its t by 1000)";
    if o1 < d0 || o0 > d1 {
        return Err(format!(
            "the {what} covers t = {} … {} s and the data t = {} … {} s: they do not overlap; \
             {ms}",
            short(o0),
            short(o1),
            short(d0),
            short(d1)
        ));
    }
    if sparse {
        let (so, sd) = (o1 - o0, d1 - d0);
        if sd > 0.0 && so >= TIME_BASE_RATIO * sd {
            return Err(format!(
                "the {what} spans {} s and the data {} s ({:.0} times longer); {ms}",
                short(so),
                short(sd),
                so / sd
            ));
        }
        return Ok(());
    }
    if let (Some(so), Some(sd)) = (median_step(other), median_step(data)) {
        let ratio = (so / sd).max(sd / so);
        if ratio >= TIME_BASE_RATIO {
            return Err(format!(
                "the {what}'s median time step is {} s and the data's {} s ({ratio:.0} times {}); \
                 {ms}",
                short(so),
                short(sd),
                if so > sd { "longer" } else { "shorter" }
            ));
        }
    }
    Ok(())
}

/// Options of [`evaluate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalOptions {
    /// Evaluate samples at or after this time, s.
    pub from: f64,
    /// Evaluate samples before this time, s.
    pub until: f64,
    /// |Ω_ref| above which a sample is "fast", rad/s.
    pub fast: f64,
    /// Fit the reference's rotation and delay.
    pub fit_reference: bool,
    /// A known rotation vector `θ` (rad) and delay `τ` (s) of the reference (from a
    /// calibration, module `dynamic`), applied when the reference is not fitted.
    pub reference_map: Option<(Vec3, f64)>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            from: f64::NEG_INFINITY,
            until: f64::INFINITY,
            fast: 5.0,
            fit_reference: true,
            reference_map: None,
        }
    }
}

/// The result of [`evaluate`].
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// Samples evaluated (unsaturated, in range, matched to the reference).
    pub samples: usize,
    /// Of them fast.
    pub fast_samples: usize,
    /// Left out as saturated.
    pub saturated: usize,
    /// Median `|ΔΩ|` on all evaluated samples, rad/s.
    pub median_all: f64,
    /// Median `|ΔΩ|` on fast samples, rad/s.
    pub median_fast: f64,
    /// 90 % point of `|ΔΩ|` on fast samples, rad/s.
    pub p90_fast: f64,
    /// Median `|ΔΩ|/|Ω_ref|` on fast samples.
    pub relative_fast: f64,
    /// Share of fast samples with `Ω̂·Ω_ref > 0`.
    pub sign_agreement: f64,
    /// Fitted reference rotation vector `θ` (rad; zero when not fitted).
    pub rotation: Vec3,
    /// Fitted reference delay `τ` (s; zero when not fitted).
    pub delay: f64,
    /// Median Cramér–Rao bound on fast samples, rad/s (when computed).
    pub crb_fast: Option<f64>,
    /// Median `|Ω_ref|` on fast samples, rad/s.
    pub typical_rate: f64,
    /// Per evaluated sample: time, estimate, the (fitted) reference.
    pub series: Vec<(f64, Vec3, Vec3)>,
}

/// A quantile (nearest rank) of `v`; NaN when empty.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

fn rotation(theta: &Vec3) -> Mat3 {
    let a = theta.norm();
    if a < 1e-300 {
        return Mat3::identity();
    }
    *nalgebra::Rotation3::from_scaled_axis(*theta).matrix()
}

/// Compares estimates `(t, Ω̂, Ω̂̇)` with `reference` (matched by time to within a tenth of
/// the reference's median step); `crb` maps a reference rate to its bound.
pub fn evaluate(
    est: &[(f64, Vec3, Vec3)],
    reference: &Reference,
    opts: &EvalOptions,
    crb: Option<&dyn Fn(&Vec3) -> f64>,
) -> Result<Evaluation, ArrayError> {
    let rt = &reference.t;
    if rt.len() < 2 {
        return Err(ArrayError::Input("the reference needs two samples".into()));
    }
    let mut steps: Vec<f64> = rt.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let tol = 0.1 * steps[steps.len() / 2];
    let mut pairs = Vec::new(); // (t, est, ang_accel, reference)
    let mut saturated = 0;
    for &(t, w, a) in est {
        if t < opts.from || t >= opts.until {
            continue;
        }
        let k = rt.partition_point(|&x| x < t - tol);
        if k >= rt.len() || (rt[k] - t).abs() > tol {
            continue;
        }
        if reference.saturated[k] {
            saturated += 1;
            continue;
        }
        pairs.push((t, w, a, reference.rate[k]));
    }
    if pairs.is_empty() {
        return Err(ArrayError::Input(
            "no estimate matches an unsaturated reference sample in the evaluated range".into(),
        ));
    }
    let fast: Vec<usize> = (0..pairs.len())
        .filter(|&i| pairs[i].3.norm() > opts.fast)
        .collect();
    let (mut theta, mut tau) = match (opts.fit_reference, opts.reference_map) {
        (false, Some(m)) => m,
        _ => (Vec3::zeros(), 0.0),
    };
    if opts.fit_reference && fast.len() >= 20 {
        for _ in 0..6 {
            let r = rotation(&theta);
            let errs: Vec<f64> = fast
                .iter()
                .map(|&i| (pairs[i].1 - r * pairs[i].3 - pairs[i].2 * tau).norm())
                .collect();
            let cut = 5.0 * quantile(&errs, 0.5);
            // Linearised: e = Ω̂ − RΩ − τΩ̇ ≈ e0 + [RΩ]× δθ − Ω̇ δτ.
            let mut ata = nalgebra::Matrix4::<f64>::zeros();
            let mut atb = nalgebra::Vector4::<f64>::zeros();
            for (k, &i) in fast.iter().enumerate() {
                if errs[k] > cut {
                    continue;
                }
                let (w, a, g) = (pairs[i].1, pairs[i].2, r * pairs[i].3);
                let e0 = w - g - a * tau;
                let sk = kinematics::skew(&g);
                for row in 0..3 {
                    let j =
                        nalgebra::Vector4::new(sk[(row, 0)], sk[(row, 1)], sk[(row, 2)], -a[row]);
                    ata += j * j.transpose();
                    atb -= j * e0[row];
                }
            }
            let Some(step) = ata.try_inverse().map(|inv| inv * atb) else {
                break;
            };
            // Left-multiplied small rotation: R ← exp(δθ) R, as a rotation vector.
            let dr = rotation(&Vec3::new(step[0], step[1], step[2])) * r;
            theta = nalgebra::Rotation3::from_matrix(&dr).scaled_axis();
            tau += step[3];
        }
    }
    let r = rotation(&theta);
    let mut all = Vec::new();
    let mut fast_err = Vec::new();
    let mut rel = Vec::new();
    let mut agree = 0usize;
    let mut rates = Vec::new();
    let mut bounds = Vec::new();
    let mut series = Vec::with_capacity(pairs.len());
    for &(t, w, a, g) in &pairs {
        let g = r * g + a * tau;
        let e = (w - g).norm();
        all.push(e);
        series.push((t, w, g));
        if g.norm() > opts.fast {
            fast_err.push(e);
            rel.push(e / g.norm());
            rates.push(g.norm());
            agree += usize::from(w.dot(&g) > 0.0);
            if let Some(f) = crb {
                bounds.push(f(&g));
            }
        }
    }
    Ok(Evaluation {
        samples: pairs.len(),
        fast_samples: fast_err.len(),
        saturated,
        median_all: quantile(&all, 0.5),
        median_fast: quantile(&fast_err, 0.5),
        p90_fast: quantile(&fast_err, 0.9),
        relative_fast: quantile(&rel, 0.5),
        sign_agreement: if fast_err.is_empty() {
            f64::NAN
        } else {
            agree as f64 / fast_err.len() as f64
        },
        rotation: theta,
        delay: tau,
        crb_fast: crb.map(|_| quantile(&bounds, 0.5)),
        typical_rate: quantile(&rates, 0.5),
        series,
    })
}

/// Per-sensor noise (1-σ) and the start of the stillest window of `window` samples
/// (least summed variance over the sensors), searched in steps of `window/5`.
pub fn stillest_window(rows: &[Vec<f64>], window: usize) -> Option<(usize, Vec<f64>)> {
    if rows.len() < window || window < 3 {
        return None;
    }
    let m = rows[0].len();
    let sd_at = |start: usize| -> Vec<f64> {
        (0..m)
            .map(|j| {
                let mean = rows[start..start + window]
                    .iter()
                    .map(|r| r[j])
                    .sum::<f64>()
                    / window as f64;
                (rows[start..start + window]
                    .iter()
                    .map(|r| (r[j] - mean).powi(2))
                    .sum::<f64>()
                    / (window - 1) as f64)
                    .sqrt()
            })
            .collect()
    };
    let best = (0..=rows.len() - window)
        .step_by((window / 5).max(1))
        .min_by(|&a, &b| {
            let va: f64 = sd_at(a).iter().map(|s| s * s).sum();
            let vb: f64 = sd_at(b).iter().map(|s| s * s).sum();
            va.total_cmp(&vb)
        })?;
    Some((best, sd_at(best)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reference rotated by a known small rotation and delayed to first order is fitted
    /// back, and the statistics then vanish.
    #[test]
    fn reference_rotation_and_delay_are_fitted() {
        let theta = Vec3::new(0.01, -0.02, 0.015);
        let tau = -1.5e-3;
        let r = rotation(&theta);
        let mut est = Vec::new();
        let mut reference = Reference::default();
        for i in 0..400 {
            let t = i as f64 * 0.016;
            let w = Vec3::new((3.0 * t).sin() * 20.0, (2.0 * t).cos() * 15.0, 8.0 + t);
            let a = Vec3::new(60.0 * (3.0 * t).cos(), -30.0 * (2.0 * t).sin(), 1.0);
            // The estimate is the truth; the reference is R⁻¹(w − τ a).
            est.push((t, w, a));
            reference.t.push(t);
            reference.rate.push(r.transpose() * (w - a * tau));
            reference.saturated.push(i % 50 == 7);
        }
        let ev = evaluate(&est, &reference, &EvalOptions::default(), None).unwrap();
        assert!((ev.rotation - theta).norm() < 1e-9, "{:?}", ev.rotation);
        assert!((ev.delay - tau).abs() < 1e-12);
        assert!(ev.median_fast < 1e-9);
        assert_eq!(ev.saturated, 8);
        assert_eq!(ev.sign_agreement, 1.0);
        // Without the fit the error is the rotation's and the delay's.
        let raw = evaluate(
            &est,
            &reference,
            &EvalOptions {
                fit_reference: false,
                ..EvalOptions::default()
            },
            None,
        )
        .unwrap();
        assert!(raw.median_fast > 0.05);
    }

    #[test]
    fn reference_file_round_trip_and_errors() {
        let r = Reference {
            t: vec![0.0, 0.016],
            rate: vec![Vec3::new(1.0, -2.0, 3.5), Vec3::zeros()],
            saturated: vec![false, true],
        };
        let mut out = Vec::new();
        write_reference(&mut out, &r).unwrap();
        let back = parse_reference(out.as_slice(), "r.csv").unwrap();
        assert_eq!(back, r);
        let e = parse_reference(
            "t,ang_rate_x,ang_rate_y,ang_rate_z\n0,1,2,x\n".as_bytes(),
            "r.csv",
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("r.csv, line 2, column 'ang_rate_z'"), "{e}");
        let e = parse_reference("t,ang_rate_x\n".as_bytes(), "r.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no column 'ang_rate_y'"), "{e}");
        // A separator at the end of each row had been read as an empty column of data, and a
        // ';' header was worded apart from every other reader.
        let e = parse_reference(
            "t,ang_rate_x,ang_rate_y,ang_rate_z\n0,1,2,3,\n".as_bytes(),
            "r.csv",
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "r.csv, line 2: 5 fields where the header has 4 (a separator at the end of the line?)"
        );
        let e = parse_reference("t;ang_rate_x\n0;1\n".as_bytes(), "r.csv")
            .unwrap_err()
            .to_string();
        let want = formats::foreign_header("t;ang_rate_x").unwrap();
        assert_eq!(e, format!("r.csv, line 1: {want}"));
        // Milliseconds against seconds, and disjoint ranges.
        let data: Vec<f64> = (0..100).map(|i| 0.016 * i as f64).collect();
        let ms: Vec<f64> = data.iter().map(|t| 1000.0 * t).collect();
        assert!(check_time_base("reference", &data, &data, false).is_ok());
        let e = check_time_base("reference", &ms, &data, false).unwrap_err();
        assert!(e.contains("(1000 times longer)"), "{e}");
        let later: Vec<f64> = data.iter().map(|t| t + 10.0).collect();
        let e = check_time_base("reference", &later, &data, false).unwrap_err();
        assert!(e.contains("do not overlap"), "{e}");
    }
}
