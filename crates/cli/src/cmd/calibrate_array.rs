//! `gyrofree calibrate-array --layout L --data D [--reference R] [--until T] -o CAL.csv`:
//! the array calibration of `arrays::calibrate` — per-axis gain rows (a 3×3 gain/misalignment
//! matrix per triad) and biases from the still intervals, and the units' sampling clocks from
//! the accelerometers alone, then with a reference the units' positions, small rotations of
//! their axes (`--no-unit-rotations` to keep the static directions), the reference's
//! rotation and a common delay from the moving part (`arrays::dynamic`), or without one and
//! with `--self-calibrate` the positions and the unit rotations from the accelerometers alone
//! (`arrays::selfcal`; `--hold-scale` fits their shape with the scale held at the nominal one)
//! — written as a
//! calibrated array layout, every parameter with its 1-σ on stdout (and in `--params P` as
//! CSV), and a held-out check at the end.

use std::fmt::Write as _;
use std::path::PathBuf;

use arrays::calibrate::{CalibrateOptions, calibrate_array};
use arrays::dynamic::DynamicOptions;
use arrays::evaluate::read_reference;
use arrays::layout::write_array_layout;
use arrays::selfcal::SelfCalOptions;
use formats::fmt_f64;

use crate::error::{CliResult, bad_input, failure};
use crate::output::{Outputs, write_all};

/// Flags of `gyrofree calibrate-array`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  gyrofree calibrate-array --layout mimu/layout.csv --data mimu/data.csv \
                  --reference mimu/reference.csv --until 545.6 -o cal.csv"
)]
pub struct Args {
    /// The array layout (with `unit` columns grouping the axes of a triad).
    #[arg(long)]
    pub layout: PathBuf,
    /// The sensor data.
    #[arg(long)]
    pub data: PathBuf,
    #[command(flatten)]
    pub columns: crate::args::DataColumns,
    /// A reference rate (to find still intervals, for the dynamic fit of positions and for
    /// the held-out check).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Calibrate on samples before this time (s); the rest, after a 1-s gap, is held out.
    #[arg(long, value_parser = crate::args::parse_nonneg)]
    pub until: Option<f64>,
    /// Local gravity, m/s² (fixes the scale of the gains).
    #[arg(long, default_value_t = 9.80665, value_parser = crate::args::parse_positive)]
    pub gravity: f64,
    /// Do not estimate the units' sampling clocks.
    #[arg(long)]
    pub no_timing: bool,
    /// Keep the positions nominal (no dynamic fit with the reference).
    #[arg(long)]
    pub no_dynamic: bool,
    /// In the dynamic fit and the self-calibration, keep every unit's axes as the static fit
    /// gives them (no per-unit rotations, written as `UNIT,rotation_x|y|z` rows of --params
    /// otherwise).
    #[arg(long)]
    pub no_unit_rotations: bool,
    /// Without --reference: fit the units' positions from the accelerometers alone
    /// (self-calibration, `arrays::selfcal`) before the clocks.
    #[arg(long, conflicts_with = "reference")]
    pub self_calibrate: bool,
    /// With --self-calibrate: hold the array's scale at the nominal one and fit only the shape
    /// of the positions (the accelerometers alone determine the scale only through the
    /// dynamics, weakly on a real recording).
    #[arg(long, requires = "self_calibrate")]
    pub hold_scale: bool,
    /// With --self-calibrate: the filter's process model, white `snap` (state Ω, Ω̇, Ω̈) or
    /// white `jerk` (state Ω, Ω̇). Snap models a smooth motion to a higher order between samples
    /// (docs/real-data.md, "Positions without a reference").
    #[arg(long, requires = "self_calibrate", value_enum, default_value_t = SelfCalProcess::Snap)]
    pub selfcal_process: SelfCalProcess,
    /// Period of the units' own sampling clocks, s (held: the accelerometers determine it poorly).
    #[arg(long, default_value_t = 1e-3, value_parser = crate::args::parse_positive)]
    pub clock_period: f64,
    /// Also write every parameter with its 1-σ as CSV here.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// The calibrated layout to write.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
}

/// The self-calibration's process model (`arrays::selfcal::Process`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SelfCalProcess {
    /// White snap: state (Ω, Ω̇, Ω̈).
    Snap,
    /// White jerk: state (Ω, Ω̇).
    Jerk,
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let mut inputs = vec![
        ("--layout", args.layout.as_path()),
        ("--data", args.data.as_path()),
    ];
    if let Some(r) = &args.reference {
        inputs.push(("--reference", r.as_path()));
    }
    let mut outputs = vec![("-o", args.output.as_path())];
    if let Some(p) = &args.params {
        outputs.push(("--params", p.as_path()));
    }
    let out = Outputs::new(&inputs, &outputs)?;
    // Positions in millimetres questioned as `reconstruct` does.
    let layout = crate::plausible::read_array_layout(&args.layout)?;
    // Times in milliseconds questioned as `reconstruct` does (the reference is checked
    // against these times below, so both in milliseconds would pass that check).
    let data = crate::plausible::read_data(&args.data, &layout.layout, args.columns.matching())?;
    crate::cmd::evaluate::check_readings(&layout.layout, &args.layout, &data, &args.data)?;
    // The stages that solve the samples (the clocks, the self-calibration, and with a
    // reference the dynamic fit and the held-out check) need a layout that resolves them; the
    // static fit alone needs only the directions.
    let solves_samples = !args.no_timing
        || args.self_calibrate
        || (args.reference.is_some() && (!args.no_dynamic || args.until.is_some()));
    if solves_samples {
        crate::cmd::evaluate::check_per_sample(&layout, &args.layout)?;
    }
    // The clocks' period below the host's step, as `evaluate` requires of a layout's clocks
    // (`evaluate::check_clocks`): 1e308 s had kept the clock search running for minutes.
    if let Some(step) = crate::cmd::evaluate::median_step(&data.t)
        && !args.no_timing
        && args.clock_period >= step
    {
        return Err(bad_input(format!(
            "--clock-period {} s is not below the sample step of {} ({} s): a unit's own clock \
             ticks faster than the host samples (0.001 for a 1-kHz clock)",
            fmt_f64(args.clock_period),
            args.data.display(),
            crate::cmd::evaluate::shown_step(step)
        )));
    }
    let reference = args.reference.as_ref().map(read_reference).transpose()?;
    if let (Some(r), Some(path)) = (&reference, &args.reference) {
        crate::cmd::evaluate::check_reference_rates(r, path)?;
        arrays::evaluate::check_time_base("reference", &r.t, &data.t, false)
            .map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
    }
    let opts = CalibrateOptions {
        until: args.until,
        gravity: args.gravity,
        timing: !args.no_timing,
        dynamic: !args.no_dynamic,
        dynamic_options: DynamicOptions {
            fit_unit_rotations: !args.no_unit_rotations,
            ..DynamicOptions::default()
        },
        nominal_period: args.clock_period,
        self_calibrate: args.self_calibrate,
        selfcal_options: SelfCalOptions {
            fix_scale: args.hold_scale,
            fit_unit_rotations: !args.no_unit_rotations,
            process: match args.selfcal_process {
                SelfCalProcess::Snap => arrays::selfcal::Process::WhiteSnap,
                SelfCalProcess::Jerk => arrays::selfcal::Process::WhiteJerk,
            },
            ..SelfCalOptions::default()
        },
        ..CalibrateOptions::default()
    };
    let cal = calibrate_array(&layout, &data.t, &data.rows, reference.as_ref(), &opts)
        .map_err(|e| crate::cmd::evaluate::blame(e, &args.layout, &args.data))?;
    let mut text = Vec::new();
    write_array_layout(&mut text, &cal.layout)
        .map_err(|e| failure(format!("cannot write {}: {e}", args.output.display())))?;
    let mut params = String::from("owner,parameter,value,sigma,unit\n");
    for p in &cal.params {
        let _ = writeln!(
            params,
            "{},{},{},{},{}",
            p.owner,
            p.name,
            fmt_f64(p.value),
            fmt_f64(p.sigma),
            p.unit
        );
    }
    write_all(&out, &args.output, &text)?;
    if let Some(p) = &args.params {
        write_all(&out, p, params.as_bytes())?;
    }
    for n in &cal.notes {
        println!("{n}");
    }
    println!("\n| owner | parameter | value | 1-σ | unit |\n|---|---|---|---|---|");
    for p in &cal.params {
        println!(
            "| {} | {} | {:.6} | {:.2e} | {} |",
            p.owner, p.name, p.value, p.sigma, p.unit
        );
    }
    println!();
    if let Some((nominal, calibrated)) = cal.held_out_static {
        println!(
            "held-out still poses: residual {calibrated:.4} m/s² RMS calibrated, {nominal:.4} \
             nominal"
        );
    }
    match &cal.held_out {
        Some(e) => println!(
            "held-out check (after t = {:.1} s): |Ω| > 5 rad/s on {} samples: median \
             {:.3} rad/s, 90 % {:.3}, relative {:.1} %, sign {:.2} % (reference rotation \
             [{:.4}, {:.4}, {:.4}] rad and delay {:.2} ms fitted)",
            args.until.unwrap_or(0.0) + opts.gap,
            e.fast_samples,
            e.median_fast,
            e.p90_fast,
            100.0 * e.relative_fast,
            100.0 * e.sign_agreement,
            e.rotation.x,
            e.rotation.y,
            e.rotation.z,
            1e3 * e.delay
        ),
        None => println!(
            "no held-out check: give --until T with a --reference to evaluate the rest of the \
             record"
        ),
    }
    Ok(())
}
