//! An array layout: the uni-axial sensors of a [`Layout`] grouped into units (the axes of one
//! triaxial chip, which share a position and a sampling clock), with each unit's clock model.
//!
//! # File columns
//! The layout CSV of crate `formats` (`name,x,y,z,dx,dy,dz[,bias,scale,noise]`) with the
//! optional columns
//!
//! | column | meaning |
//! |---|---|
//! | `unit` | the unit an axis belongs to (empty: a unit of its own) |
//! | `delay` | a constant sampling delay of the axis, s (positive: sampled later) |
//! | `clock_period` | `T`, s: the unit's own sample period (≈ 1 ms on the MIMU4444BT) |
//! | `clock_beat` | `s`, cycles of the unit's clock per host sample, modulo 1 |
//! | `clock_phase` | `φ`, cycles, at the first host sample of the calibration record (within ±[`MAX_PHASE`]) |
//!
//! The clock columns are the same on every row of a unit. The sawtooth model of
//! [`ClockModel`]: the host reads the unit's latest sample, which is `a(n) = T·frac(φ + s·n)`
//! old at host sample `n`.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use formats::{FormatError, LayoutTable};
use kinematics::Layout;

/// The sampling clock of one unit (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockModel {
    /// `T`, s.
    pub period: f64,
    /// `s`, cycles per host sample (modulo 1; the sign matters).
    pub beat: f64,
    /// `φ`, cycles, at host sample 0.
    pub phase: f64,
}

impl ClockModel {
    /// The age of the unit's sample at host sample `n`, s: `T·frac(φ + s·n)`.
    pub fn age(&self, n: f64) -> f64 {
        let x = self.phase + self.beat * n;
        self.period * (x - x.floor())
    }
}

/// A layout with units, delays and clocks.
#[derive(Clone, Debug)]
pub struct ArrayLayout {
    /// The sensors.
    pub layout: Layout,
    /// Per-sensor 1-σ noise, m/s².
    pub noise: Option<Vec<f64>>,
    /// Per-sensor unit name (a sensor without one is a unit of its own, named as the sensor).
    pub unit: Vec<String>,
    /// Per-sensor constant delay, s.
    pub delay: Vec<f64>,
    /// Per-sensor clock (the same within a unit).
    pub clock: Vec<Option<ClockModel>>,
}

impl ArrayLayout {
    /// A layout without units: every sensor is its own unit, no delay, no clock.
    pub fn plain(layout: Layout, noise: Option<Vec<f64>>) -> Self {
        let unit = layout.names().map(str::to_owned).collect();
        let n = layout.len();
        Self {
            layout,
            noise,
            unit,
            delay: vec![0.0; n],
            clock: vec![None; n],
        }
    }

    /// The units in order of first appearance: name and the indices of their sensors.
    pub fn units(&self) -> Vec<(String, Vec<usize>)> {
        let mut order: Vec<(String, Vec<usize>)> = Vec::new();
        let mut at: HashMap<&str, usize> = HashMap::new();
        for (j, u) in self.unit.iter().enumerate() {
            match at.get(u.as_str()) {
                Some(&k) => order[k].1.push(j),
                None => {
                    at.insert(u, order.len());
                    order.push((u.clone(), vec![j]));
                }
            }
        }
        order
    }

    /// Index of each sensor's unit in [`ArrayLayout::units`].
    pub fn unit_index(&self) -> Vec<usize> {
        let mut idx = vec![0; self.layout.len()];
        for (k, (_, members)) in self.units().iter().enumerate() {
            for &j in members {
                idx[j] = k;
            }
        }
        idx
    }

    /// The clock of each unit (`None` when any of its sensors has none).
    pub fn unit_clocks(&self) -> Vec<Option<ClockModel>> {
        self.units()
            .iter()
            .map(|(_, m)| m.iter().map(|&j| self.clock[j]).collect::<Option<Vec<_>>>())
            .map(|c| c.and_then(|c| c.first().copied()))
            .collect()
    }

    /// Whether every unit carries a clock model.
    pub fn has_clocks(&self) -> bool {
        self.clock.iter().all(Option::is_some)
    }
}

/// The largest magnitude of a `clock_phase` an array layout accepts, cycles (see
/// [`from_table`]; the beat's bound is 1).
pub const MAX_PHASE: f64 = 1e6;

/// Reads an array layout file.
pub fn read_array_layout(path: impl AsRef<Path>) -> Result<ArrayLayout, FormatError> {
    let path = path.as_ref();
    let table = formats::read_layout(path)?;
    from_table(table, &path.display().to_string())
}

/// Parses an array layout from its text; `name` names it in errors.
pub fn parse_array_layout(text: &str, name: &str) -> Result<ArrayLayout, FormatError> {
    from_table(formats::parse_layout(text.as_bytes(), name)?, name)
}

/// The array view of a layout table: units (a sensor without one is its own unit), delays and
/// clocks (all three clock columns or none; one clock per unit).
pub fn from_table(table: LayoutTable, name: &str) -> Result<ArrayLayout, FormatError> {
    let file = |message: String| FormatError::File {
        path: name.into(),
        message,
    };
    let mut a = ArrayLayout::plain(table.layout, table.noise);
    if let Some(units) = table.unit {
        for (j, u) in units.into_iter().enumerate() {
            if !u.is_empty() {
                a.unit[j] = u;
            }
        }
    }
    if let Some(d) = table.delay {
        a.delay = d;
    }
    match (table.clock_period, table.clock_beat, table.clock_phase) {
        (None, None, None) => {}
        (Some(p), Some(b), Some(f)) => {
            for j in 0..a.layout.len() {
                a.clock[j] = Some(ClockModel {
                    period: p[j],
                    beat: b[j],
                    phase: f[j],
                });
            }
        }
        _ => {
            return Err(file(
                "a clock needs all three columns clock_period, clock_beat and clock_phase".into(),
            ));
        }
    }
    check_geometry(&a.layout, name)?;
    check_instrument(&a.layout, name)?;
    for (u, members) in a.units() {
        let first = a.clock[members[0]];
        if members.iter().any(|&j| a.clock[j] != first) {
            return Err(file(format!(
                "the sensors of unit '{u}' have different clock columns"
            )));
        }
        // A beat counts modulo 1: beyond ±1 it is a whole number of cycles plus its fractional
        // part, and the phase tracking walks every wrap of the sawtooth (a beat of 1e15 had not
        // finished in a minute).
        if let Some(c) = first
            && c.beat.abs() > 1.0
        {
            return Err(file(format!(
                "the clock_beat {} of unit '{u}' is not within [-1, 1]: a beat is cycles of the \
                 unit's clock per host sample, modulo 1 (give its fractional part)",
                formats::fmt_f64(c.beat)
            )));
        }
        // A phase counts modulo 1 as well, but only its fractional part is used (the age is
        // `T·frac(φ + s·n)`), so a whole number of cycles is harmless while the double keeps
        // that fraction: within ±MAX_PHASE it is kept to 1.2e-10 cycle or better (0.12 ps at
        // T = 1 ms, far below the microseconds the clocks are estimated to), and a record of
        // a million host samples reaches that size in `s·n` anyway. Beyond, the fraction
        // erodes: a phase of 1e20 cycles has no fractional part left (its spacing is 16384
        // cycles) and stood for any phase at all.
        if let Some(c) = first
            && c.phase.abs() > MAX_PHASE
        {
            return Err(file(format!(
                "the clock_phase {} of unit '{u}' is not within ±{MAX_PHASE:e}: a phase is \
                 cycles modulo 1, and a double that large has no fractional part left (give \
                 its fractional part)",
                formats::fmt_f64(c.phase)
            )));
        }
    }
    Ok(a)
}

/// Refuses a layout whose geometry is not finite, naming the first sensor at fault: every
/// solver's equations take each sensor's row `[s, r × s, M]` of the per-sample system `[H G]`
/// (`M = ½(s rᵀ + r sᵀ) − (s·r) I` with its off-diagonal entries doubled, as
/// `recon::linear::system_matrix` has them). A layout's numbers are finite when read, but a
/// coordinate near the largest double (1e308 m) makes `r × s` or `M` overflow; refused here
/// it is a layout error whatever command reads the layout (`evaluate` had named the data
/// file for it, and the dynamic fit of `calibrate-array` had not stopped in ten minutes). Smaller
/// extreme positions (1e154 m, denormals) give finite rows and are judged by the solvers
/// (rank and conditioning).
pub fn check_geometry(layout: &Layout, name: &str) -> Result<(), FormatError> {
    for s in layout.sensors() {
        let m = s.quadratic_form() * 2.0;
        if s.lever().iter().chain(m.iter()).all(|v| v.is_finite()) {
            continue;
        }
        let r = s.position();
        return Err(FormatError::File {
            path: name.into(),
            message: format!(
                "sensor '{}' at ({}, {}, {}) m: its lever arm r × s or its quadratic form \
                 overflows (not finite), so no solver can use it (positions are in metres)",
                s.name(),
                formats::fmt_f64(r.x),
                formats::fmt_f64(r.y),
                formats::fmt_f64(r.z)
            ),
        });
    }
    Ok(())
}

/// The range of a sensor's scale factor `k` that [`check_instrument`] accepts, in magnitude
/// (its sign may be either). `k` converts m/s² into the data's unit: 1 for m/s², 0.102 for g,
/// about 4e5 for the counts of a 24-bit converter over ±2 g (2²³ counts per 19.6 m/s²), 1e8
/// for a 32-bit one; 1e-9 would be data in units of 1e9 m/s². Beyond either end the cell is
/// not a unit conversion but a typo or a corrupt value, and the solvers would divide the
/// readings by it or weigh the sensor by it by as many orders of magnitude.
pub const SCALE_RANGE: (f64, f64) = (1e-9, 1e9);

/// The largest bias referred to the input, `|b/k|` in m/s², that [`check_instrument`]
/// accepts: 1e8 g, a thousand times the full scale of the largest shock accelerometers
/// (1e5 g). A bias is an offset within the sensor's measuring range; beyond that bound it is
/// a typo or a corrupt cell. The per-sample solvers fail from about 1e18 m/s² on one sensor
/// of the MIMU excerpt ("the start of the refinement is not finite", which `evaluate` had
/// reported against the data file) and had read 1e9 to 1e16 (scoring garbage, as any wrong
/// bias does).
pub const MAX_BIAS: f64 = recon::sequence::MAX_ACCELERATION;

/// Refuses a layout whose instrument errors are out of range, naming the file, the first
/// sensor at fault and its column: a scale factor whose magnitude is outside [`SCALE_RANGE`],
/// or a bias whose value referred to the input (`b/k`, m/s²) exceeds [`MAX_BIAS`]. The
/// calibrated reading is `(y − b)/k`: with a bias of 1e308 (or 1e18) every reading of the
/// sensor becomes that large, and the solvers' arithmetic on it failed later in words that
/// named the data file; with a scale of 5e-324 the calibrated readings overflow.
pub fn check_instrument(layout: &Layout, name: &str) -> Result<(), FormatError> {
    let (low, high) = SCALE_RANGE;
    for s in layout.sensors() {
        let (b, k) = (s.bias(), s.scale());
        let fault = if !(low..=high).contains(&k.abs()) {
            Some((
                "scale",
                format!(
                    "the scale factor {} is not within {low:e} to {high:e} in magnitude: it \
                     converts m/s² into the data's unit (the calibrated reading is (y − b)/k)",
                    formats::fmt_f64(k)
                ),
            ))
        } else if (b / k).abs() > MAX_BIAS {
            Some((
                "bias",
                format!(
                    "the bias {} (b/k = {} m/s² referred to the input) is beyond \
                     ±{MAX_BIAS:e} m/s²: no accelerometer reads that far, and its calibrated \
                     readings (y − b)/k would be that large",
                    formats::fmt_f64(b),
                    formats::fmt_f64(b / k)
                ),
            ))
        } else {
            None
        };
        if let Some((column, message)) = fault {
            return Err(FormatError::File {
                path: name.into(),
                message: format!("sensor '{}', column '{column}': {message}", s.name()),
            });
        }
    }
    Ok(())
}

/// The layout table of an array layout (the `unit` column always; `delay` and the clock
/// columns when any sensor has them).
pub fn to_table(a: &ArrayLayout) -> LayoutTable {
    let mut t = LayoutTable::new(a.layout.clone());
    t.noise = a.noise.clone();
    t.unit = Some(a.unit.clone());
    if a.delay.iter().any(|d| *d != 0.0) {
        t.delay = Some(a.delay.clone());
    }
    if a.clock.iter().all(Option::is_some) {
        let c: Vec<ClockModel> = a.clock.iter().flatten().copied().collect();
        t.clock_period = Some(c.iter().map(|c| c.period).collect());
        t.clock_beat = Some(c.iter().map(|c| c.beat).collect());
        t.clock_phase = Some(c.iter().map(|c| c.phase).collect());
    }
    t
}

/// Writes an array layout (see [`to_table`]).
pub fn write_array_layout(out: &mut impl Write, a: &ArrayLayout) -> std::io::Result<()> {
    formats::write_layout_table(out, &to_table(a), false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_with_units_and_clocks() {
        let text = "name,x,y,z,dx,dy,dz,unit,clock_period,clock_beat,clock_phase\n\
                    a,0.1,0,0,1,0,0,u1,0.001,0.01,0.25\n\
                    b,0.1,0,0,0,1,0,u1,0.001,0.01,0.25\n\
                    # a comment\n\
                    c,0,0.1,0,0,0,1,u2,0.001,-0.02,0.5\n";
        let a = parse_array_layout(text, "l.csv").unwrap();
        assert_eq!(a.units().len(), 2);
        assert_eq!(a.unit_index(), vec![0, 0, 1]);
        assert!(a.has_clocks());
        assert_eq!(a.unit_clocks()[1].unwrap().beat, -0.02);
        let mut out = Vec::new();
        write_array_layout(&mut out, &a).unwrap();
        let b = parse_array_layout(std::str::from_utf8(&out).unwrap(), "m.csv").unwrap();
        assert_eq!(b.unit, a.unit);
        assert_eq!(b.clock, a.clock);
        assert_eq!(b.layout, a.layout);
        // The age of the sample is a sawtooth in [0, T).
        let c = a.unit_clocks()[0].unwrap();
        assert!((c.age(0.0) - 0.00025).abs() < 1e-15);
        assert!((c.age(100.0) - 0.00025).abs() < 1e-12);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let text = "name,x,y,z,dx,dy,dz,unit,clock_period,clock_beat,clock_phase\n\
                    a,0.1,0,0,1,0,0,u1,0.001,x,0.25\n";
        let e = parse_array_layout(text, "l.csv").unwrap_err().to_string();
        assert!(e.starts_with("l.csv, line 2"), "{e}");
        assert!(e.contains("clock_beat"), "{e}");
        let text = "name,x,y,z,dx,dy,dz,unit,clock_period,clock_beat,clock_phase\n\
                    a,0.1,0,0,1,0,0,u1,0.001,0.1,0.25\n\
                    b,0.1,0,0,1,0,0,u1,0.001,0.2,0.25\n";
        let e = parse_array_layout(text, "l.csv").unwrap_err().to_string();
        assert!(e.contains("different clock"), "{e}");
        let text = "name,x,y,z,dx,dy,dz,unit,clock_period,clock_beat,clock_phase\n\
                    a,0.1,0,0,1,0,0,u1,0.001,-1e15,0.25\n";
        let e = parse_array_layout(text, "l.csv").unwrap_err().to_string();
        assert!(
            e.contains("the clock_beat -1e15 of unit 'u1' is not within"),
            "{e}"
        );
        // A phase of 1e20 cycles has no fractional part left: refused; 1e6 keeps it.
        for (phase, read) in [
            ("1e20", false),
            ("-1e300", false),
            ("1e6", true),
            ("-3.25", true),
        ] {
            let t = text.replace("-1e15", "0.01").replace("0.25", phase);
            match parse_array_layout(&t, "l.csv") {
                Ok(a) => assert!(read, "{phase}: {:?}", a.clock[0]),
                Err(e) => {
                    let e = e.to_string();
                    let start =
                        format!("l.csv: the clock_phase {phase} of unit 'u1' is not within");
                    assert!(!read && e.starts_with(&start), "{phase}: {e}");
                }
            }
        }
        let text = text.replace("-1e15", "-1");
        assert_eq!(
            parse_array_layout(&text, "l.csv").unwrap().clock[0]
                .unwrap()
                .beat,
            -1.0
        );
        let e = parse_array_layout("name,x,y,z,dx,dy,dz\na,0,0,0,0,0,0\n", "l.csv")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("l.csv, line 2"), "{e}");
    }

    #[test]
    fn a_geometry_that_overflows_is_refused_when_read() {
        let head = "name,x,y,z,dx,dy,dz\n";
        let rest = "b,0,0.1,0,0,1,0\nc,0,0,0.1,0,0,1\n";
        // `M` overflows: (s rᵀ + rᵀ s) has 2e308 on the diagonal.
        for a in [
            "a,1e308,0,0,1,0,0\n",
            "a,1e308,-1e308,0,1,0,0\n",
            "a,0,1e308,0,0,1,0\n",
        ] {
            let e = parse_array_layout(&format!("{head}{a}{rest}"), "l.csv")
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("l.csv: sensor 'a' at ("), "{e}");
            assert!(e.contains("1e308") && e.contains("overflows"), "{e}");
        }
        // Finite rows: read (the solvers judge their rank and conditioning).
        for a in [
            "a,1e154,-1e154,1e154,1,0,0\n",
            "a,5e-324,5e-324,0,1,0,0\n",
            "a,0.1,0,0,1e-300,0,0\n",
            "a,1e307,0,0,0,1,0\n",
        ] {
            parse_array_layout(&format!("{head}{a}{rest}"), "l.csv").unwrap();
        }
    }

    #[test]
    fn instrument_errors_out_of_range_are_refused_naming_sensor_and_column() {
        let head = "name,x,y,z,dx,dy,dz,bias,scale\n";
        let rest = "b,0,0.1,0,0,1,0,0,1\nc,0,0,0.1,0,0,1,0,1\n";
        for (a, column, shown) in [
            (
                "a,0.1,0,0,1,0,0,1e308,1\n",
                "bias",
                "the bias 1e308 (b/k = 1e308",
            ),
            ("a,0.1,0,0,1,0,0,-1e18,1\n", "bias", "the bias -1e18"),
            // Within the bound as a raw value, beyond it referred to the input.
            (
                "a,0.1,0,0,1,0,0,1e5,1e-5\n",
                "bias",
                "b/k = 10000000000 m/s²",
            ),
            (
                "a,0.1,0,0,1,0,0,0,5e-324\n",
                "scale",
                "the scale factor 5e-324",
            ),
            (
                "a,0.1,0,0,1,0,0,0,-1e308\n",
                "scale",
                "the scale factor -1e308",
            ),
            (
                "a,0.1,0,0,1,0,0,0,1.1e9\n",
                "scale",
                "the scale factor 1100000000",
            ),
        ] {
            let e = parse_array_layout(&format!("{head}{a}{rest}"), "l.csv")
                .unwrap_err()
                .to_string();
            let start = format!("l.csv: sensor 'a', column '{column}': ");
            assert!(e.starts_with(&start) && e.contains(shown), "{e}");
        }
        // The bounds themselves, and a negative scale (an axis mounted the other way), read.
        for a in [
            "a,0.1,0,0,1,0,0,1e9,1\n",
            "a,0.1,0,0,1,0,0,-1e9,1\n",
            "a,0.1,0,0,1,0,0,1e18,1e9\n",
            "a,0.1,0,0,1,0,0,0,1e-9\n",
            "a,0.1,0,0,1,0,0,0.3,-1.02\n",
        ] {
            parse_array_layout(&format!("{head}{a}{rest}"), "l.csv").unwrap();
        }
    }
}
