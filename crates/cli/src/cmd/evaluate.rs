//! `gyrofree evaluate --layout L --data D --reference R [--from T] [--json J] [--svg-dir S]`:
//! reconstruct `Ω` from the accelerometers and compare it with a reference rate (library:
//! `arrays::evaluate`): median, 90 % and relative error on `|Ω| > 5 rad/s`, sign agreement,
//! saturated samples excluded, the Cramér–Rao bound with the noise measured in the stillest
//! 2-s window of the data, and, unless `--no-fit-reference`, the reference's frame rotation and
//! delay fitted (3 + 1 parameters, first order with the accelerometers' `Ω̇`) and printed;
//! `--reference-map P` applies those of a calibration instead (`calibrate-array --params P`),
//! so that nothing is fitted on the scored part.
//!
//! The reconstruction is the one of `arrays::estimator`: the default estimator (the RTS
//! smoother, or `--solver NAME`) decides the sign of `Ω` from the dynamics, and the per-sample
//! model gives its value, timing-aware when the layout carries clock columns (or `--timing T`
//! gives a per-sample offset table: `t` and one column per unit, s); `--smoothed` scores the
//! estimator's own output on the timing-corrected data instead. The whole data file is reconstructed; only
//! samples at or after `--from` are scored.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use arrays::estimator::{RecordOptions, Timing, reconstruct_record};
use arrays::evaluate::{EvalOptions, evaluate, read_reference, stillest_window};
use kinematics::Vec3;

use crate::error::{CliResult, bad_input, failure};
use crate::output::{Outputs, write_all};
use crate::plot::{Series, line_plot};

/// Flags of `gyrofree evaluate`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  gyrofree evaluate --layout cal.csv --data mimu/data.csv \
                  --reference mimu/reference.csv --from 546.6 --svg-dir plots"
)]
pub struct Args {
    /// The (calibrated) array layout.
    #[arg(long)]
    pub layout: PathBuf,
    /// The sensor data.
    #[arg(long)]
    pub data: PathBuf,
    #[command(flatten)]
    pub columns: crate::args::DataColumns,
    /// The reference rate (`t,ang_rate_x,ang_rate_y,ang_rate_z[,saturated]`).
    #[arg(long)]
    pub reference: PathBuf,
    /// Score samples at or after this time, s.
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::parse_finite)]
    pub from: Option<f64>,
    /// |Ω| above which a sample counts as fast, rad/s.
    #[arg(long, default_value_t = 5.0, value_parser = crate::args::parse_nonneg)]
    pub fast: f64,
    /// Per-sample offsets table (t and one column per unit, s) instead of the layout's clocks.
    #[arg(long)]
    pub timing: Option<PathBuf>,
    /// Ignore the layout's clock columns (no timing).
    #[arg(long)]
    pub no_clocks: bool,
    /// Compare with the reference as given (no rotation and delay fitted).
    #[arg(long)]
    pub no_fit_reference: bool,
    /// Apply the reference's rotation and delay of a calibration (`calibrate-array --params`
    /// CSV: rows `reference,rotation_x|y|z` and `reference,delay`) instead of fitting them.
    #[arg(long, conflicts_with = "no_fit_reference")]
    pub reference_map: Option<PathBuf>,
    /// The estimator that decides the sign (engine name; default: the default estimator, the
    /// smoother for N ≥ 7).
    #[arg(long)]
    pub solver: Option<String>,
    /// Score the estimator's own output (on the timing-corrected data) instead of the
    /// per-sample model with the estimator's sign.
    #[arg(long)]
    pub smoothed: bool,
    /// Ω at the first sample, rad/s (else the sign comes from the accelerometers' dynamics).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::parse_initial_rate)]
    pub initial_rate: Option<Vec3>,
    /// Write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write omega.svg and error.svg into this folder.
    #[arg(long)]
    pub svg_dir: Option<PathBuf>,
}

/// The reference's rotation vector (rad) and delay (s) from a `calibrate-array --params` CSV
/// (read as every gyrofree file, `formats::CsvTable`).
fn read_reference_map(path: &PathBuf) -> CliResult<(Vec3, f64)> {
    let mut table = formats::CsvTable::open(path)?;
    let what = "calibrate-array --params file (owner,parameter,value,…)";
    let oc = table.require("owner", what, None)?;
    let pc = table.require("parameter", what, None)?;
    let vc = table.require("value", what, None)?;
    let names = ["rotation_x", "rotation_y", "rotation_z", "delay"];
    let mut found: [Option<f64>; 4] = [None; 4];
    while table.next_row()? {
        if table.text(oc)? != "reference" {
            continue;
        }
        let Some(k) = names.iter().position(|n| table.text(pc).ok() == Some(*n)) else {
            continue;
        };
        if found[k].replace(table.number(vc)?).is_some() {
            return Err(table
                .line_error(format!("a second row 'reference,{}'", names[k]))
                .into());
        }
    }
    let get = |k: usize| {
        found[k].ok_or_else(|| {
            bad_input(format!(
                "{}: no row 'reference,{}' (a calibration with a dynamic fit writes it)",
                path.display(),
                names[k]
            ))
        })
    };
    Ok((Vec3::new(get(0)?, get(1)?, get(2)?), get(3)?))
}

/// A per-sample timing table (`t` and one offset column per unit, s), read as every gyrofree
/// file (`formats::CsvTable`); further columns are ignored.
pub(crate) fn read_timing(
    path: &PathBuf,
    units: &[String],
) -> CliResult<(Vec<f64>, Vec<Vec<f64>>)> {
    let mut table = formats::CsvTable::open(path)?;
    let what = "timing table (t and one column per unit)";
    let tc = table.require("t", what, Some("seconds"))?;
    let uc: Vec<usize> = units
        .iter()
        .map(|u| table.require(u, what, Some("seconds")))
        .collect::<Result<_, _>>()?;
    let (mut t, mut rows) = (Vec::new(), Vec::new());
    let mut last = None;
    while table.next_row()? {
        t.push(table.time(tc, &mut last)?);
        rows.push(
            uc.iter()
                .map(|&k| table.number(k))
                .collect::<Result<Vec<f64>, _>>()?,
        );
    }
    if t.is_empty() {
        return Err(bad_input(format!(
            "{}: the file has no rows",
            path.display()
        )));
    }
    Ok((t, rows))
}

/// How the offsets of a timing table's `rows` are taken, for the line that names the timing
/// model: relative to the units' mean instant (`Timing::Table`), so that Ω belongs to the time
/// stamp, and how far the rows' means were from zero when they were not.
pub(crate) fn timing_table_note(rows: &[Vec<f64>]) -> String {
    let common = rows
        .iter()
        .map(|r| arrays::timing::common_offset(r).abs())
        .fold(0.0, f64::max);
    if common > 0.0 {
        format!(
            " (offsets relative to the units' mean instant, so that Ω belongs to the time \
             stamp: each row's mean over the units, up to {} ms, removed)",
            formats::fmt_f64(common * 1e3)
        )
    } else {
        String::new()
    }
}

/// The error of a reconstruction or calibration, naming the file at fault: the layout when
/// it cannot serve (rank, conditioning, too few sensors: a position of 1e308 m had been
/// reported against the data file), the data otherwise.
pub(crate) fn blame(e: arrays::ArrayError, layout: &Path, data: &Path) -> crate::error::CliError {
    use recon::ReconError as R;
    let file = match &e {
        arrays::ArrayError::Recon(
            R::TooFewSensors { .. }
            | R::TooManySensors { .. }
            | R::RankDeficient { .. }
            | R::IllConditioned { .. }
            | R::NotThisArrangement { .. },
        ) => layout,
        _ => data,
    };
    bad_input(format!("{}: {e}", file.display()))
}

/// Refuses, naming the layout file `path`, a layout on which one sample does not determine
/// `Ω` with its noise levels (fewer than 9 independent sensors; an `H` of too low a rank or
/// too ill-conditioned, weighted by the noise: a position of 1e20 m among millimetres, every
/// unit at one point, a noise level of 1e-300; a noise level that is not positive; a scale of
/// 1e308 is refused before, when the layout is read: `arrays::layout::check_instrument`): the set-up of the per-sample solver (`recon::ml`, given a start rate so that
/// only the layout is judged). `evaluate` and `calibrate-array` call it before the record is
/// solved; their errors from the solving had named the data file for these (calibrate-array's
/// dynamic fit: "a sample's H is rank-deficient").
pub(crate) fn check_per_sample(layout: &arrays::layout::ArrayLayout, path: &Path) -> CliResult {
    let opts = recon::Options::new()
        .with_initial_rate(Some(Vec3::zeros()))
        .with_noise(layout.noise.clone());
    recon::ml::MlSolver::new(&layout.layout, &opts)
        .map(|_| ())
        .map_err(|e| bad_input(format!("{}: {e}", path.display())))
}

/// Refuses, naming the data file `data` (sensor and time), a reading whose calibrated value
/// `(y − b)/k` (with the bias and scale of the layout `layout`, read from `layout_path`) is
/// beyond [`arrays::layout::MAX_BIAS`] (1e9 m/s², 1e8 g: no accelerometer reads that far).
/// `evaluate` and `calibrate-array` call it after
/// reading the data: a cell of 1e40 or 1e308 had stopped `evaluate` with "D.csv: the start of
/// the refinement is not finite" and `calibrate-array` with "D.csv: sensor 'imu1_x': direction
/// is not finite".
pub(crate) fn check_readings(
    layout: &kinematics::Layout,
    layout_path: &Path,
    data: &formats::Data,
    path: &Path,
) -> CliResult {
    for (t, row) in data.t.iter().zip(&data.rows) {
        check_reading_row(layout, layout_path, *t, row, path)?;
    }
    Ok(())
}

/// [`check_readings`] on one row `row` (layout order) at time `t` (`reconstruct`'s timing
/// route calls it as it reads the data file's times).
pub(crate) fn check_reading_row(
    layout: &kinematics::Layout,
    layout_path: &Path,
    t: f64,
    row: &[f64],
    path: &Path,
) -> CliResult {
    let limit = arrays::layout::MAX_BIAS;
    for (s, &y) in layout.sensors().iter().zip(row) {
        let p = (y - s.bias()) / s.scale();
        if p.abs() <= limit {
            continue;
        }
        let calibrated = if p == y {
            String::new()
        } else {
            format!(
                " ({} m/s² calibrated by the bias and scale of {})",
                formats::fmt_f64(p),
                layout_path.display()
            )
        };
        return Err(bad_input(format!(
            "{}: sensor '{}' at t = {} s reads {}{calibrated}, beyond ±{limit:e} m/s²: no \
             accelerometer reads that far (a corrupt cell, or a column in another unit)",
            path.display(),
            s.name(),
            formats::fmt_f64(t),
            formats::fmt_f64(y)
        )));
    }
    Ok(())
}

/// The largest reference rate component [`check_reference_rates`] accepts, rad/s: 160 000
/// revolutions per second, a thousand times beyond the range of any gyroscope (the
/// MIMU4444BT's is ±2000 °/s, 35 rad/s).
pub(crate) const MAX_REFERENCE_RATE: f64 = 1e6;

/// Refuses, naming the reference file `path` and the time, a reference rate component beyond
/// [`MAX_REFERENCE_RATE`]. `evaluate` and `calibrate-array` call it after reading the
/// reference: a cell of 1e40 rad/s had stopped the dynamic fit of `calibrate-array` with an
/// error naming the layout (its condition number), one of 1e100 with one naming the data file.
pub(crate) fn check_reference_rates(
    reference: &arrays::evaluate::Reference,
    path: &Path,
) -> CliResult {
    for (t, w) in reference.t.iter().zip(&reference.rate) {
        if let Some((axis, v)) = ["x", "y", "z"]
            .iter()
            .zip(w.iter())
            .find(|(_, v)| v.abs() > MAX_REFERENCE_RATE)
        {
            return Err(bad_input(format!(
                "{}: the rate ang_rate_{axis} = {} rad/s at t = {} s is beyond \
                 ±{MAX_REFERENCE_RATE:e} rad/s, which no gyroscope reads (a corrupt cell, or \
                 a column in another unit: rates are in rad/s)",
                path.display(),
                formats::fmt_f64(*v),
                formats::fmt_f64(*t)
            )));
        }
    }
    Ok(())
}

/// Refuses the timing table `path` (times `t`, and in each of `rows` the offsets of `units`, s)
/// for the data file `data` whose times are `data_t`, with one sentence naming both files
/// (`evaluate --timing` and `reconstruct --timing` call it):
///
/// - when its times are not those of the data (`arrays::evaluate::check_time_base`, a sparse
///   table: the ranges do not overlap, or the table spans [`TIME_BASE_RATIO`] times the data's
///   span or more): a table of another record, or times in milliseconds;
/// - when an offset is the data's median sample step or more: a unit's sampling offset is
///   within one period of its own clock, which ticks faster than the host samples, and the
///   timing model is of first order in it; an offset of a step or more is milliseconds read as
///   seconds, or a table of another record.
///
/// [`TIME_BASE_RATIO`]: arrays::evaluate::TIME_BASE_RATIO
pub(crate) fn check_timing(
    path: &Path,
    t: &[f64],
    rows: &[Vec<f64>],
    units: &[String],
    data: &Path,
    data_t: &[f64],
) -> CliResult {
    let refuse = |reason: String| {
        bad_input(format!(
            "{} does not fit the data {}: {reason}",
            path.display(),
            data.display()
        ))
    };
    arrays::evaluate::check_time_base("timing table", t, data_t, true).map_err(refuse)?;
    let Some(step) = median_step(data_t) else {
        return Ok(());
    };
    for (ti, row) in t.iter().zip(rows) {
        if let Some((u, v)) = units.iter().zip(row).find(|(_, v)| v.abs() >= step) {
            return Err(refuse(format!(
                "the offset {} s of unit '{u}' at t = {} s is not within the data's sample \
                 step ({} s): offsets are in seconds (if they are milliseconds, divide them by \
                 1000)",
                formats::fmt_f64(*v),
                formats::fmt_f64(*ti),
                shown_step(step)
            )));
        }
    }
    Ok(())
}

/// The median sample step of the times `t` (`None` for fewer than two).
pub(crate) fn median_step(t: &[f64]) -> Option<f64> {
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    steps.get(steps.len() / 2).copied()
}

/// A sample step as shown in a refusal: four significant digits (it is a difference of times).
pub(crate) fn shown_step(step: f64) -> String {
    formats::fmt_f64(format!("{step:.3e}").parse().unwrap_or(step))
}

/// Refuses the clocks of the layout `path` (`layout`'s units) for the data file `data` whose
/// times are `data_t` when a unit's clock period is the data's median sample step or more,
/// with one sentence naming both files (`evaluate` and `reconstruct` call it for a layout with
/// clocks): the sawtooth model has each unit's clock tick faster than the host samples, as
/// [`check_timing`] has the offsets within a step. On the 62.5-Hz excerpt every unit's period
/// set to 0.1 s had been read and scored a median error of 17.5 rad/s (1.94 with the calibrated
/// 1 ms), 1e100 s had given a fitted reference delay of 4e63 ms, and 1e308 s had not finished.
pub(crate) fn check_clocks(
    path: &Path,
    layout: &arrays::layout::ArrayLayout,
    data: &Path,
    data_t: &[f64],
) -> CliResult {
    let Some(step) = median_step(data_t) else {
        return Ok(());
    };
    let units = layout.units();
    let clocks = layout.unit_clocks();
    for ((u, _), c) in units.iter().zip(&clocks) {
        if let Some(c) = c
            && c.period >= step
        {
            return Err(bad_input(format!(
                "{} does not fit the data {}: the clock period {} s of unit '{u}' is not below \
                 the data's sample step ({} s): a unit's own clock ticks faster than the host \
                 samples (clock_period is in seconds: 0.001 for a 1-kHz clock)",
                path.display(),
                data.display(),
                formats::fmt_f64(c.period),
                shown_step(step)
            )));
        }
    }
    Ok(())
}

/// Refuses a `--from` after the last sample of the data or of the reference, naming the
/// file that ends first (before the reconstruction, whose time it would waste; the
/// comparison would otherwise find nothing to score and could only blame the reference).
fn check_from(args: &Args, data_t: &[f64], reference_t: &[f64]) -> CliResult {
    let Some(from) = args.from else {
        return Ok(());
    };
    let last = |t: &[f64]| t.last().copied().unwrap_or(f64::NEG_INFINITY);
    let (file, end) = if last(data_t) <= last(reference_t) {
        (&args.data, last(data_t))
    } else {
        (&args.reference, last(reference_t))
    };
    if from > end {
        return Err(bad_input(format!(
            "--from {} s is after the last sample of {} (t = {} s): nothing would be evaluated",
            formats::fmt_f64(from),
            file.display(),
            formats::fmt_f64(end)
        )));
    }
    Ok(())
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let mut inputs = vec![
        ("--layout", args.layout.as_path()),
        ("--data", args.data.as_path()),
        ("--reference", args.reference.as_path()),
    ];
    if let Some(t) = &args.timing {
        inputs.push(("--timing", t.as_path()));
    }
    if let Some(m) = &args.reference_map {
        inputs.push(("--reference-map", m.as_path()));
    }
    let omega_svg = args.svg_dir.as_ref().map(|d| d.join("omega.svg"));
    let error_svg = args.svg_dir.as_ref().map(|d| d.join("error.svg"));
    let mut outputs = Vec::new();
    if let Some(j) = &args.json {
        outputs.push(("--json", j.as_path()));
    }
    if let (Some(a), Some(b)) = (&omega_svg, &error_svg) {
        outputs.push(("--svg-dir", a.as_path()));
        outputs.push(("--svg-dir", b.as_path()));
    }
    let out = Outputs::new(&inputs, &outputs)?;
    // Positions in millimetres questioned as `reconstruct` does.
    let layout = crate::plausible::read_array_layout(&args.layout)?;
    check_per_sample(&layout, &args.layout)?;
    // Times in milliseconds questioned as `reconstruct` does (the reference is checked
    // against these times below, so both in milliseconds would pass that check).
    let data = crate::plausible::read_data(&args.data, &layout.layout, args.columns.matching())?;
    check_readings(&layout.layout, &args.layout, &data, &args.data)?;
    let reference = read_reference(&args.reference)?;
    check_reference_rates(&reference, &args.reference)?;
    let reference_map = args
        .reference_map
        .as_ref()
        .map(read_reference_map)
        .transpose()?;
    arrays::evaluate::check_time_base("reference", &reference.t, &data.t, false)
        .map_err(|e| bad_input(format!("{}: {e}", args.reference.display())))?;
    check_from(args, &data.t, &reference.t)?;
    let units: Vec<String> = layout.units().into_iter().map(|(u, _)| u).collect();
    let (timing, model) = match (&args.timing, args.no_clocks) {
        (Some(path), _) => {
            let (t, rows) = read_timing(path, &units)?;
            check_timing(path, &t, &rows, &units, &args.data, &data.t)?;
            let note = timing_table_note(&rows);
            (Timing::Table(t, rows), format!("timing table{note}"))
        }
        (None, false) if layout.has_clocks() => {
            check_clocks(&args.layout, &layout, &args.data, &data.t)?;
            let clocks = layout.unit_clocks().into_iter().flatten().collect();
            (Timing::Clocks(clocks), "clocks of the layout".to_string())
        }
        _ => (Timing::None, "no timing (ml)".to_string()),
    };
    let opts = RecordOptions {
        initial_rate: args.initial_rate,
        estimator: args.solver.clone(),
        smoothed: args.smoothed,
        ..RecordOptions::default()
    };
    let rec = reconstruct_record(&layout, &data.t, &data.rows, &timing, &opts)
        .map_err(|e| blame(e, &args.layout, &args.data))?;
    // Noise of the stillest 2-s window for the Cramér–Rao bound.
    let mut steps: Vec<f64> = data.t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let dt = steps.get(steps.len() / 2).copied().unwrap_or(1.0);
    let window = ((2.0 / dt).round() as usize).max(10);
    let crb = stillest_window(&data.rows, window)
        .filter(|(_, s)| s.iter().all(|v| *v > 0.0))
        .and_then(|(_, sigma)| recon::crb::CrbModel::new(&layout.layout, &sigma).ok());
    let bound = crb.as_ref().map(|m| move |w: &Vec3| m.rate_bound(w));
    let est: Vec<(f64, Vec3, Vec3)> = data
        .t
        .iter()
        .zip(&rec.motion)
        .map(|(&t, m)| (t, m.ang_rate, m.ang_accel))
        .collect();
    let ev = evaluate(
        &est,
        &reference,
        &EvalOptions {
            from: args.from.unwrap_or(f64::NEG_INFINITY),
            fast: args.fast,
            fit_reference: !args.no_fit_reference && reference_map.is_none(),
            reference_map,
            ..EvalOptions::default()
        },
        bound.as_ref().map(|f| f as &dyn Fn(&Vec3) -> f64),
    )
    .map_err(|e| bad_input(format!("{}: {e}", args.reference.display())))?;
    let crb_text = ev
        .crb_fast
        .map_or("not available (no still window)".to_string(), |c| {
            format!("{c:.3} rad/s")
        });
    let estimator = args
        .solver
        .clone()
        .unwrap_or_else(|| arrays::estimator::default_estimator(&layout).to_string());
    if rec.segments.0 > 0 {
        println!(
            "model: {model}; estimator {estimator}, sign decided on {} segments ({} flipped)",
            rec.segments.0, rec.segments.1
        );
    } else {
        println!(
            "model: {model}; estimator {estimator} ({}){}",
            if args.smoothed {
                "its own output"
            } else {
                "its sign, Ω from the per-sample model"
            },
            // Too few fast samples leave the jerk untuned (`None`): said in words, where
            // a record of one row had printed "jerk NaN".
            rec.tuning.map_or(String::new(), |tn| match tn.jerk {
                Some(q) => format!(
                    ", noise ×{:.1} and jerk {q:.3e} rad²/s⁵ from {} fast samples",
                    tn.noise_factor, tn.fast
                ),
                None => format!(
                    ", noise ×{:.1} from {} fast samples (too few to tune the jerk: the \
                     estimator chooses it)",
                    tn.noise_factor, tn.fast
                ),
            })
        );
    }
    // Without fast samples the statistics on them are not defined: a dash in the table (null
    // in the JSON), and the sentence says why, instead of NaN.
    let fast = ev.fast_samples > 0;
    let cell = |v: f64, text: String| {
        if fast && v.is_finite() {
            text
        } else {
            "—".into()
        }
    };
    if fast {
        println!(
            "evaluated {} samples ({} saturated excluded), {} with |Ω| > {} rad/s (median |Ω| \
             {:.1})",
            ev.samples, ev.saturated, ev.fast_samples, args.fast, ev.typical_rate
        );
    } else {
        println!(
            "evaluated {} samples ({} saturated excluded), none with |Ω| > {} rad/s: the \
             statistics on fast samples are not defined (a lower --fast, or a faster part of the \
             record)",
            ev.samples, ev.saturated, args.fast
        );
    }
    println!(
        "| median abs(ΔΩ), abs(Ω) > {f} | 90 % | relative | sign agreement | median, all | CRB (median) |\n\
         |---|---|---|---|---|---|\n| {} | {} | {} | {} | {} | {} |",
        cell(ev.median_fast, format!("{:.3} rad/s", ev.median_fast)),
        cell(ev.p90_fast, format!("{:.3}", ev.p90_fast)),
        cell(
            ev.relative_fast,
            format!("{:.1} %", 100.0 * ev.relative_fast)
        ),
        cell(
            ev.sign_agreement,
            format!("{:.2} %", 100.0 * ev.sign_agreement)
        ),
        if ev.median_all.is_finite() {
            format!("{:.3}", ev.median_all)
        } else {
            "—".into()
        },
        if fast { crb_text } else { "—".into() },
        f = args.fast
    );
    if let Some((r, d)) = reference_map {
        println!(
            "reference map of the calibration: rotation [{:.5}, {:.5}, {:.5}] rad ({:.3}°), \
             delay {:.3} ms",
            r.x,
            r.y,
            r.z,
            r.norm().to_degrees(),
            1e3 * d
        );
    } else if !args.no_fit_reference && !fast {
        println!("reference not fitted: it is fitted on the fast samples, and there are none");
    } else if !args.no_fit_reference {
        println!(
            "reference fitted: rotation [{:.5}, {:.5}, {:.5}] rad ({:.3}°), delay {:.3} ms",
            ev.rotation.x,
            ev.rotation.y,
            ev.rotation.z,
            ev.rotation.norm().to_degrees(),
            1e3 * ev.delay
        );
    }
    if let Some(j) = &args.json {
        let mut s = String::from("{\n");
        let num = |v: f64| {
            if v.is_finite() {
                format!("{v}")
            } else {
                "null".into()
            }
        };
        let _ = writeln!(s, "  \"model\": \"{model}\",");
        let _ = writeln!(s, "  \"samples\": {},", ev.samples);
        let _ = writeln!(s, "  \"saturated\": {},", ev.saturated);
        let _ = writeln!(s, "  \"fast_samples\": {},", ev.fast_samples);
        let _ = writeln!(s, "  \"fast_threshold\": {},", num(args.fast));
        let _ = writeln!(s, "  \"median_fast\": {},", num(ev.median_fast));
        let _ = writeln!(s, "  \"p90_fast\": {},", num(ev.p90_fast));
        let _ = writeln!(s, "  \"relative_fast\": {},", num(ev.relative_fast));
        let _ = writeln!(s, "  \"sign_agreement\": {},", num(ev.sign_agreement));
        let _ = writeln!(s, "  \"median_all\": {},", num(ev.median_all));
        let _ = writeln!(
            s,
            "  \"crb_fast\": {},",
            ev.crb_fast.map_or("null".into(), num)
        );
        // Not fitted for want of fast samples: null, not the zeros the fit started from.
        let unfitted = !fast && reference_map.is_none() && !args.no_fit_reference;
        let fitted = |v: f64| if unfitted { "null".into() } else { num(v) };
        let _ = writeln!(
            s,
            "  \"reference_rotation\": [{}, {}, {}],",
            fitted(ev.rotation.x),
            fitted(ev.rotation.y),
            fitted(ev.rotation.z)
        );
        let _ = writeln!(s, "  \"reference_delay\": {}", fitted(ev.delay));
        s.push_str("}\n");
        write_all(&out, j, s.as_bytes())?;
    }
    if let (Some(dir), Some(a), Some(b)) = (&args.svg_dir, &omega_svg, &error_svg) {
        std::fs::create_dir_all(dir)
            .map_err(|e| failure(format!("cannot create {}: {e}", dir.display())))?;
        let axis = |k: usize, est: bool| -> Vec<(f64, f64)> {
            ev.series
                .iter()
                .map(|(t, w, g)| (*t, if est { w[k] } else { g[k] }))
                .collect()
        };
        let series = [
            Series {
                label: "Ω̂ x",
                points: axis(0, true),
            },
            Series {
                label: "ref x",
                points: axis(0, false),
            },
            Series {
                label: "Ω̂ y",
                points: axis(1, true),
            },
            Series {
                label: "ref y",
                points: axis(1, false),
            },
            Series {
                label: "Ω̂ z",
                points: axis(2, true),
            },
            Series {
                label: "ref z",
                points: axis(2, false),
            },
        ];
        let err = [Series {
            label: "abs(Ω̂ − Ω_ref)",
            points: ev
                .series
                .iter()
                .map(|(t, w, g)| (*t, (w - g).norm()))
                .collect(),
        }];
        // Plots are written through temporary files too.
        let tmp = tempdir_in(dir)?;
        line_plot(
            &tmp.join("omega.svg"),
            "Ω from the accelerometers and the reference",
            "t (s)",
            "rad/s",
            &series,
        )?;
        line_plot(
            &tmp.join("error.svg"),
            "Error against the reference",
            "t (s)",
            "rad/s",
            &err,
        )?;
        for (name, target) in [("omega.svg", a), ("error.svg", b)] {
            let bytes = std::fs::read(tmp.join(name))
                .map_err(|e| failure(format!("cannot read back {name}: {e}")))?;
            write_all(&out, target, &bytes)?;
        }
        let _ = std::fs::remove_dir_all(&tmp);
    }
    Ok(())
}

fn tempdir_in(dir: &Path) -> CliResult<PathBuf> {
    let p = dir.join(format!(".gyrofree-evaluate-{}", std::process::id()));
    std::fs::create_dir_all(&p)
        .map_err(|e| failure(format!("cannot create {}: {e}", p.display())))?;
    Ok(p)
}
