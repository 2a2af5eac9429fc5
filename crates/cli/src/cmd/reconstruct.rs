//! `gyrofree reconstruct`: σ_L, Ω̇ and Ω at every sample from the outputs of a known layout.
//!
//! Streams each data file through the chosen estimator (constant memory for a per-sample one)
//! and writes the motion CSV of CLI.md: the ten motion columns, then the estimator's diagnostic
//! columns (for a per-sample solver `branches`, the real solutions `Ω` it saw, `±Ω` counted
//! apart, and `separation`, rad/s from the reported `Ω` to the nearest other branch, `inf` when
//! none), and, when a noise level is known (`--noise-sigma` or the layout's `noise` column),
//! `crb_rate`: the Cramér–Rao bound on Ω at the estimate, √trace of its covariance block
//! (rad/s). The estimator comes from the shared registry (`engine::build`: the special
//! arrangements of crate `layouts` first, then the general solvers; no `--solver` means the
//! registry's default) and is driven by `recon::Driver`, which owns the time, gap and
//! finiteness checks.
//!
//! A layout with a sampling clock for every unit (the output of `calibrate-array`: columns
//! `unit`, `clock_period`, `clock_beat`, `clock_phase`) is reconstructed timing-aware, as
//! `evaluate` does (`arrays::estimator::TimingEstimator`): the units' per-sample offsets are
//! tracked on the record itself from the accelerometers, and enter the per-sample model to first
//! order; `--timing T` gives a per-sample table of offsets instead (`t` and one column per unit,
//! s; checked against each data file as `evaluate --timing` checks it), `--no-clocks` ignores
//! the clocks. The estimator holds the whole record; its diagnostic columns are `cost` (the
//! projected cost of the sample) and `offset_spread` (the largest minus the smallest offset of
//! the units at that sample, s).
//!
//! One file (`--data d.csv -o m.csv`) runs the threaded pipeline (`crate::pipeline`): reading,
//! solving and writing overlap. Several files or folders (`--data a.csv b.csv dir/ --out-dir
//! D`) run as a batch (`crate::batch`): files in parallel, each failure named, a summary line,
//! exit 2 when any failed. Outputs are written atomically and never over an input
//! (`crate::output`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use formats::{DataMatch, DataReader, MotionWriter};
use kinematics::{Layout, Vec3};
use recon::{Driver, Estimator, Options, Output, ReconError, sequence::MAX_DIAG};

use crate::batch;
use crate::error::{CliError, CliResult, bad_input, failure};
use crate::output::{Outputs, write_error};
use crate::pipeline::{self, Mode, Stages};
use crate::progress::Progress;

/// Flags of `gyrofree reconstruct`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  gyrofree reconstruct --layout L.csv --data data.csv \
                        --initial-rate 0,0,0 -o motion.csv\n  gyrofree reconstruct --layout \
                        L.csv --data runs/ extra.csv --out-dir motions/"
)]
pub struct Args {
    /// The layout CSV (positions and directions of the sensors).
    #[arg(long)]
    pub layout: PathBuf,
    /// The sensor-data CSV (`t` and one column per layout sensor); several files or folders
    /// (their .csv files) make a batch, written to --out-dir.
    #[arg(long, num_args = 1.., required = true)]
    pub data: Vec<PathBuf>,
    #[command(flatten)]
    pub columns: crate::args::DataColumns,
    /// The solver: smoother (default for N ≥ 7), filter, auto (default below 7), pencil,
    /// vreeburg, ml, linear, or a special arrangement's.
    #[arg(long)]
    pub solver: Option<String>,
    /// Ω at the first sample, rad/s (fixes the sign and the branch).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::parse_initial_rate)]
    pub initial_rate: Option<Vec3>,
    /// White-noise standard deviation of every sensor, m/s² (overrides the layout's `noise`).
    #[arg(long, value_parser = crate::args::parse_nonneg)]
    pub noise_sigma: Option<f64>,
    /// Spectral density of the angular jerk of the filter/smoother's process model, rad²/s⁵
    /// (default: chosen from the record by the innovation likelihood).
    #[arg(long, value_parser = crate::args::parse_nonneg)]
    pub jerk: Option<f64>,
    /// The motion CSV to write (one data file).
    #[arg(short = 'o', long = "output", conflicts_with = "out_dir")]
    pub output: Option<PathBuf>,
    /// The folder of the motion CSVs of a batch: one per data file, with its file name
    /// (created when missing).
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Files reconstructed at once in a batch (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: Option<u16>,
    /// No progress bar (it is shown only on a terminal, for inputs over 4 MB).
    #[arg(long, short = 'q')]
    pub quiet: bool,
    /// Per-sample sampling-time offsets of the layout's units (t and one column per unit, s),
    /// instead of the clocks the layout carries.
    #[arg(long)]
    pub timing: Option<PathBuf>,
    /// Ignore the layout's clock columns (no sampling-time offsets).
    #[arg(long, conflicts_with = "timing")]
    pub no_clocks: bool,
}

/// The timing-aware route: the array layout, its units' timing and the options.
struct TimingRoute {
    layout: arrays::layout::ArrayLayout,
    timing: arrays::estimator::Timing,
    opts: arrays::estimator::RecordOptions,
    what: String,
    /// The `--timing` table's file and the units of its columns, when the offsets come from
    /// one: each data file is checked against it.
    table: Option<(PathBuf, Vec<String>)>,
}

impl TimingRoute {
    /// Refuses a `--timing` table that does not fit the data file `data`:
    /// [`crate::cmd::evaluate::check_timing`], the check of `evaluate --timing`. It needs the
    /// data's median step and time range, so the data's times are read first, as the pipeline
    /// reads them (its errors are the pipeline's); the timing estimator holds the whole record
    /// and solves only at its end anyway. Measured on a 49.6 MB file of 108 750 rows × 24
    /// sensors (release build): this read takes 0.05–0.1 s, the reconstruction 17 s.
    /// The clocks of the layout (`layout_path`) are checked against each data file so too
    /// ([`crate::cmd::evaluate::check_clocks`]: a clock period below the data's step), and so
    /// are the readings ([`crate::cmd::evaluate::check_reading_row`]: within ±1e9 m/s²
    /// calibrated).
    fn check(&self, data: &Path, layout: &Layout, layout_path: &Path, m: DataMatch) -> CliResult {
        let table = match (&self.table, &self.timing) {
            (Some((path, units)), arrays::estimator::Timing::Table(t, rows)) => {
                Some((path, units, t, rows))
            }
            (None, arrays::estimator::Timing::Clocks(_)) => None,
            _ => return Ok(()),
        };
        let mut reader = DataReader::open(data, layout, m)?;
        let mut row = vec![0.0; reader.width()];
        let mut data_t = Vec::new();
        while let Some(ti) = reader.next_into(&mut row)? {
            // The per-sample model of this route takes every reading as it is (the recursive
            // estimators' gate would drop a corrupt one): a reading of 1e40 m/s² had ended the
            // run with "the start of the refinement is not finite".
            crate::cmd::evaluate::check_reading_row(layout, layout_path, ti, &row, data)?;
            data_t.push(ti);
        }
        match table {
            Some((path, units, t, rows)) => {
                crate::cmd::evaluate::check_timing(path, t, rows, units, data, &data_t)
            }
            None => crate::cmd::evaluate::check_clocks(layout_path, &self.layout, data, &data_t),
        }
    }
}

/// What every file of a run shares: the layout, the options, the solver's name.
struct Setup<'a> {
    args: &'a Args,
    layout: Layout,
    opts: Options,
    name: String,
    timing: Option<TimingRoute>,
}

impl Setup<'_> {
    /// The estimator of one file; with [`Mode::Inline`] (a batch keeping every core busy with
    /// whole files) it runs on the calling thread alone.
    fn estimator(&self, mode: Mode) -> CliResult<Box<dyn Estimator>> {
        let serial = mode == Mode::Inline;
        if let Some(route) = &self.timing {
            return arrays::estimator::TimingEstimator::new(
                route.layout.clone(),
                route.timing.clone(),
                route.opts.clone(),
            )
            .map(|e| Box::new(e) as Box<dyn Estimator>)
            .map_err(|e| {
                bad_input(format!(
                    "{} cannot be reconstructed with {}: {e}",
                    self.args.layout.display(),
                    route.what
                ))
            });
        }
        let opts = self.opts.clone().with_serial(serial);
        engine::build(Some(&self.name), &self.layout, &opts).map_err(|e| {
            bad_input(format!(
                "{} cannot be served by solver '{}': {e}",
                self.args.layout.display(),
                self.name
            ))
        })
    }

    /// Reconstructs `data` into `output` (created through `outputs`); the number of samples.
    fn file(
        &self,
        data: &Path,
        output: &Path,
        outputs: &Outputs,
        mode: Mode,
        progress: &Progress,
    ) -> CliResult<u64> {
        let estimator = self.estimator(mode)?;
        if let Some(route) = &self.timing {
            route.check(
                data,
                &self.layout,
                &self.args.layout,
                self.args.columns.matching(),
            )?;
        }
        let reader = DataReader::open(data, &self.layout, self.args.columns.matching())?;
        // The registry appends the `crb_rate` column itself when a noise level is known.
        let columns: Vec<&str> = estimator.columns().to_vec();
        if columns.len() > MAX_DIAG {
            return Err(failure(format!(
                "solver '{}' has {} diagnostic columns, more than {MAX_DIAG}",
                self.name,
                columns.len()
            )));
        }
        let out = outputs.create(output)?;
        let writer = MotionWriter::new(out, &columns).map_err(write_error(output))?;
        let complete = |_: &mut Output| {};
        let failed = |e: ReconError, line: Option<u64>| -> CliError {
            let msg = match line {
                Some(l) => format!("{} line {l}: {e}", data.display()),
                None => format!("{}: {e}", data.display()),
            };
            if e.is_input_fault() {
                bad_input(msg)
            } else {
                failure(msg)
            }
        };
        let write_failed = write_error(output);
        let stages = Stages {
            columns: columns.len(),
            complete: &complete,
            failed: &failed,
            write_failed: &write_failed,
        };
        let mut driver = Driver::for_layout(estimator, &self.layout);
        let (writer, samples) =
            pipeline::run(reader, &mut driver, writer, &stages, mode, progress)?;
        writer.finish().map_err(write_error(output))?.commit()?;
        for line in driver.estimator().report() {
            eprintln!("gyrofree: {}: {line}", data.display());
        }
        Ok(samples)
    }
}

/// The timing-aware route when the layout carries a clock for every unit (and `--no-clocks`
/// is not given) or `--timing` gives a table; `None` otherwise. `table` is the layout file as
/// `run` read it: its array view (units and clocks, `arrays::layout::from_table`) is taken
/// from it, not from a second read of the file.
fn timing_route(
    args: &Args,
    table: &formats::LayoutTable,
    noise: &Option<Vec<f64>>,
) -> CliResult<Option<TimingRoute>> {
    use arrays::estimator::{RecordOptions, Timing};
    if args.no_clocks && args.timing.is_none() {
        return Ok(None);
    }
    let layout = arrays::layout::from_table(table.clone(), &args.layout.display().to_string())?;
    let (timing, what, table) = match &args.timing {
        Some(path) => {
            let units: Vec<String> = layout.units().into_iter().map(|(u, _)| u).collect();
            let (t, rows) = crate::cmd::evaluate::read_timing(path, &units)?;
            let note = crate::cmd::evaluate::timing_table_note(&rows);
            (
                Timing::Table(t, rows),
                format!("the offsets of {}{note}", path.display()),
                Some((path.clone(), units)),
            )
        }
        None if layout.has_clocks() => {
            let clocks: Vec<_> = layout.unit_clocks().into_iter().flatten().collect();
            let what = format!("the clocks of its {} units", clocks.len());
            (Timing::Clocks(clocks), what, None)
        }
        None => return Ok(None),
    };
    let opts = RecordOptions {
        initial_rate: args.initial_rate,
        noise: noise.clone(),
        estimator: args.solver.clone(),
        jerk: args.jerk,
        ..RecordOptions::default()
    };
    Ok(Some(TimingRoute {
        layout,
        timing,
        opts,
        what,
        table,
    }))
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let table = crate::plausible::read_layout(&args.layout)?;
    // A geometry that overflows, or instrument errors out of range, are refused as every array
    // layout is when read.
    let shown = args.layout.display().to_string();
    arrays::layout::check_geometry(&table.layout, &shown)?;
    arrays::layout::check_instrument(&table.layout, &shown)?;
    let layout = table.layout.clone();
    let noise = match args.noise_sigma {
        Some(s) => Some(vec![s; layout.len()]),
        None => table.noise.clone(),
    };
    let opts = Options::new()
        .with_initial_rate(args.initial_rate)
        .with_noise(noise)
        .with_jerk(args.jerk);
    let name = args
        .solver
        .clone()
        .unwrap_or_else(|| engine::default_name(&layout).to_string());
    if let (None, Some(special)) = (&args.solver, engine::special_arrangement(&layout)) {
        eprintln!(
            "gyrofree: the layout is the {special} arrangement; the default {name} serves it \
             (--solver {special} takes its closed form)"
        );
    }
    let recursive = engine::RECURSIVE.contains(&name.as_str());
    let timing = timing_route(args, &table, &opts.noise)?;
    let setup = Setup {
        args,
        layout,
        opts,
        name,
        timing,
    };
    // A solver that cannot serve the layout is refused before any file is touched (the
    // refusal alone on stderr: the route is announced once it can serve).
    setup.estimator(Mode::Threads)?;
    if let Some(route) = &setup.timing {
        eprintln!(
            "gyrofree: {}: timing-aware reconstruction with {} (--no-clocks to ignore them)",
            args.layout.display(),
            route.what
        );
    }
    let single = args.data.len() == 1 && !args.data[0].is_dir();
    let warn = || {
        // The recursive estimators decide the sign by likelihood and report it themselves.
        if args.initial_rate.is_none() && !recursive {
            eprintln!(
                "gyrofree: warning: no --initial-rate given; the first sample's branch is chosen \
                 by the solver's rule (smallest |Ω| for auto and pencil), so the sign of Ω is a \
                 convention"
            );
        }
    };
    match (&args.output, &args.out_dir) {
        (Some(output), None) if single => {
            let data = &args.data[0];
            let outputs = Outputs::new(
                &[("--layout", &args.layout), ("--data", data)],
                &[("-o", output)],
            )?;
            warn();
            let size = std::fs::metadata(data).map_or(0, |m| m.len());
            let progress = Progress::new(size, args.quiet);
            let done = setup.file(data, output, &outputs, Mode::Threads, &progress);
            progress.finish();
            done.map(|_| ())
        }
        (Some(_), _) => Err(bad_input(
            "-o takes the output of one data file; for several files or a folder give --out-dir",
        )),
        (None, None) => Err(bad_input(
            "no output given: -o motion.csv for one data file, --out-dir DIR for several",
        )),
        (None, Some(out_dir)) => {
            let files = batch::expand(&args.data)?;
            let (items, outputs) = batch::plan(&files, out_dir, &[("--layout", &args.layout)])?;
            warn();
            let jobs = args.jobs.map_or_else(
                || std::thread::available_parallelism().map_or(1, usize::from),
                usize::from,
            );
            // With several files in flight each core already has a whole file: the stages of
            // one file then run inline, without threads of their own.
            let mode = if jobs > 1 && items.len() > 1 {
                Mode::Inline
            } else {
                Mode::Threads
            };
            let total = files
                .iter()
                .map(|f| std::fs::metadata(f).map_or(0, |m| m.len()))
                .sum();
            let progress = Progress::new(total, args.quiet);
            let finished = AtomicUsize::new(0);
            let report = batch::run(&items, jobs, |item| {
                let r = setup.file(&item.input, &item.output, &outputs, mode, &progress);
                let k = finished.fetch_add(1, Ordering::Relaxed) + 1;
                progress.set_note(format!("{k}/{} files", items.len()));
                r
            });
            progress.finish();
            report.conclude("reconstruct", out_dir)
        }
    }
}
