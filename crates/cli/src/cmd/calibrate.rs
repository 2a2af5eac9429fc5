//! `gyrofree calibrate`: each sensor's position and direction (and optionally bias and scale
//! factor) from its output under a known motion, starting from a nominal layout.
//!
//! The motion file and the data file must hold the same samples (same count, same times).
//! Every sensor is calibrated independently (in parallel) with `calib::calibrate_layout`; the
//! calibrated layout is written as a layout CSV and a per-sensor report goes to stdout. A
//! positive `noise` column in the nominal layout is taken as the known 1-σ output noise of that
//! sensor for the uncertainty; otherwise the noise is estimated from the residual.

use std::path::{Path, PathBuf};

use calib::{CalibError, CalibOptions, Calibration, Method};
use formats::fmt_f64;
use kinematics::{Layout, Vec3};

use crate::error::{CliResult, bad_input, failure};
use crate::output::{Outputs, write_error};

/// The iteration of the calibration.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum MethodArg {
    /// Gauss–Newton, the paper's recipe.
    Gn,
    /// Levenberg–Marquardt, for starts far from the truth.
    Lm,
}

/// Flags of `gyrofree calibrate`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  gyrofree calibrate --layout nominal.csv --data data.csv --motion motion.csv --rows 0..30 -o calibrated.csv"
)]
pub struct Args {
    /// Nominal layout CSV: the starting geometry of every sensor.
    #[arg(long)]
    pub layout: PathBuf,
    /// Sensor-data CSV (`t` and one column per layout sensor).
    #[arg(long)]
    pub data: PathBuf,
    #[command(flatten)]
    pub columns: crate::args::DataColumns,
    /// Motion CSV with the known motion at the same times as the data.
    #[arg(long)]
    pub motion: PathBuf,
    /// Also estimate each sensor's bias (m/s²).
    #[arg(long)]
    pub bias: bool,
    /// Also estimate each sensor's scale factor.
    #[arg(long)]
    pub scale: bool,
    /// Use only samples A..B (0-based, B excluded; `A..` and `..B` allowed), e.g. `0..30`.
    #[arg(long, value_parser = parse_rows)]
    pub rows: Option<RowRange>,
    /// Gauss–Newton (`gn`) or Levenberg–Marquardt (`lm`).
    #[arg(long, value_enum, default_value = "gn")]
    pub method: MethodArg,
    /// Iteration cap per sensor.
    #[arg(long, default_value_t = 50, value_parser = crate::args::parse_count)]
    pub max_iterations: usize,
    /// Output layout CSV of the calibrated sensors.
    #[arg(short = 'o', long)]
    pub output: PathBuf,
}

/// A half-open range of sample indices from `--rows`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RowRange {
    /// First sample (0-based).
    pub start: usize,
    /// One past the last sample; `None`: to the end.
    pub end: Option<usize>,
}

/// Parses `A..B`, `A..` or `..B`.
pub fn parse_rows(s: &str) -> Result<RowRange, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("'{s}' is not a range A..B of sample indices"))?;
    let num = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| format!("'{t}' in '{s}' is not a sample index"))
    };
    let start = if a.trim().is_empty() { 0 } else { num(a)? };
    let end = if b.trim().is_empty() {
        None
    } else {
        Some(num(b)?)
    };
    if let Some(e) = end
        && e <= start
    {
        return Err(format!("the range '{s}' is empty"));
    }
    Ok(RowRange { start, end })
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let out = Outputs::new(
        &[
            ("--layout", &args.layout),
            ("--data", &args.data),
            ("--motion", &args.motion),
        ],
        &[("-o", &args.output)],
    )?;
    let table = crate::plausible::read_layout(&args.layout)?;
    let layout = table.layout;
    // Times in milliseconds questioned as `reconstruct` does, in both files (they are checked
    // against each other below, so both in milliseconds would pass that check).
    let motion = crate::plausible::read_motion(&args.motion)?;
    let data = crate::plausible::read_data(&args.data, &layout, args.columns.matching())?;
    check_same_samples(&args.data, &data.t, &args.motion, &motion.t)?;
    let n = data.t.len();
    let (start, end) = match args.rows {
        None => (0, n),
        Some(r) => {
            let end = r.end.unwrap_or(n);
            if end > n || r.start >= n {
                return Err(bad_input(format!(
                    "--rows {}..{} is outside the {n} samples of {} (indices 0..{n})",
                    r.start,
                    end,
                    args.data.display()
                )));
            }
            (r.start, end)
        }
    };
    let opts = CalibOptions {
        method: match args.method {
            MethodArg::Gn => Method::GaussNewton,
            MethodArg::Lm => Method::LevenbergMarquardt,
        },
        estimate_bias: args.bias,
        estimate_scale: args.scale,
        max_iterations: args.max_iterations,
        ..CalibOptions::default()
    };
    // A positive `noise` column of the layout is a known 1-σ output noise: the covariance uses
    // it instead of the residual's estimate.
    let noise = table.noise;
    let results = calib::calibrate_layout_with(
        &layout,
        &motion.motion[start..end],
        &data.rows[start..end],
        |j| CalibOptions {
            noise_sigma: noise.as_ref().map(|n| n[j]).filter(|&n| n > 0.0),
            ..opts.clone()
        },
    );
    let mut sensors = Vec::with_capacity(layout.len());
    let mut reports = Vec::with_capacity(layout.len());
    for (s, r) in layout.sensors().iter().zip(results) {
        match r {
            Ok(c) => {
                sensors.push(c.sensor.clone());
                reports.push(c);
            }
            Err(e @ CalibError::Breakdown(_)) => {
                return Err(failure(format!("sensor '{}': {e}", s.name())));
            }
            Err(e) => return Err(bad_input(format!("sensor '{}': {e}", s.name()))),
        }
    }
    println!(
        "calibrated {} sensor{} from samples {start}..{end} of {} ({} unknowns each, {})",
        layout.len(),
        if layout.len() == 1 { "" } else { "s" },
        args.data.display(),
        opts.unknowns(),
        match opts.method {
            Method::GaussNewton => "Gauss–Newton",
            Method::LevenbergMarquardt => "Levenberg–Marquardt",
        }
    );
    for c in &reports {
        print_report(c, args.bias, args.scale);
        if !c.converged {
            eprintln!(
                "gyrofree: warning: sensor '{}' did not converge in {} iterations; its estimate is the last iterate",
                c.sensor.name(),
                c.iterations
            );
        }
    }
    let calibrated = Layout::new(sensors).map_err(|e| failure(e.to_string()))?;
    write_output(&out, &args.output, &calibrated, args.bias || args.scale)
}

/// Refuses a motion file and a data file that do not describe the same samples.
fn check_same_samples(data_path: &Path, td: &[f64], motion_path: &Path, tm: &[f64]) -> CliResult {
    if td.len() != tm.len() {
        return Err(bad_input(format!(
            "{} has {} samples but {} has {}: they must hold the same samples",
            data_path.display(),
            td.len(),
            motion_path.display(),
            tm.len()
        )));
    }
    for (i, (a, b)) in td.iter().zip(tm).enumerate() {
        // Times written by gyrofree round-trip exactly; 1e-9 relative allows for files written
        // with fewer digits by other tools.
        if (a - b).abs() > 1e-9 * a.abs().max(b.abs()).max(1.0) {
            return Err(bad_input(format!(
                "sample {i} is at t = {} in {} but at t = {} in {}: the files must hold the same times",
                fmt_f64(*a),
                data_path.display(),
                fmt_f64(*b),
                motion_path.display()
            )));
        }
    }
    Ok(())
}

fn vec(v: &Vec3) -> String {
    format!("[{:.6} {:.6} {:.6}]", v.x, v.y, v.z)
}

fn sci(v: &Vec3) -> String {
    format!("[{:.2e} {:.2e} {:.2e}]", v.x, v.y, v.z)
}

fn print_report(c: &Calibration, bias: bool, scale: bool) {
    let s = &c.sensor;
    println!(
        "sensor {}: {} samples, {} iterations, {}, residual RMS {:.3e} m/s², condition {:.2e}",
        s.name(),
        c.samples,
        c.iterations,
        if c.converged {
            "converged"
        } else {
            "NOT converged"
        },
        c.residual_rms,
        c.condition
    );
    match &c.uncertainty {
        Some(u) => {
            println!("  noise σ   {:.3e} m/s²", u.noise_sigma);
            println!(
                "  position  {} m   1-σ {} m",
                vec(&s.position()),
                sci(&u.sigma_position)
            );
            println!(
                "  direction {}     1-σ {} (tilt 1-σ {:.2e} rad)",
                vec(&s.direction()),
                sci(&u.sigma_direction),
                u.sigma_angle
            );
            if let (true, Some(sb)) = (bias, u.sigma_bias) {
                println!("  bias      {:.6e} m/s²   1-σ {sb:.2e} m/s²", s.bias());
            }
            if let (true, Some(sk)) = (scale, u.sigma_scale) {
                println!("  scale     {:.8}   1-σ {sk:.2e}", s.scale());
            }
        }
        None => {
            println!("  position  {} m", vec(&s.position()));
            println!("  direction {}", vec(&s.direction()));
            if bias {
                println!("  bias      {:.6e} m/s²", s.bias());
            }
            if scale {
                println!("  scale     {:.8}", s.scale());
            }
            println!(
                "  (as many samples as unknowns: no residual left to estimate a 1-σ uncertainty)"
            );
        }
    }
}

fn write_output(out: &Outputs, path: &Path, layout: &Layout, instrument: bool) -> CliResult {
    let mut buf = Vec::new();
    formats::write_layout(&mut buf, layout, instrument, None).map_err(write_error(path))?;
    crate::output::write_all(out, path, &buf)
}
