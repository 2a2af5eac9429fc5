//! `gyrofree simulate`: a motion (the paper's or a TOML profile) and the outputs of a layout.
//!
//! The motion file always holds the true motion; `--noise` perturbs the sensor data only. The
//! layout's `bias` and `scale` columns act on the data (`y = k·p + b`). Settings come from, in
//! increasing precedence: the paper's defaults (100 samples, dt = 1 s, Ω₀ = 0), the profile
//! file, the flags.

use std::path::{Path, PathBuf};

use clap::ValueEnum;
use formats::{DataWriter, MotionWriter};
use kinematics::Vec3;
use simgen::{Integrator, MotionOptions, MotionProfile, SensorNoise};

use crate::error::{CliResult, bad_input};
use crate::output::{Outputs, write_error};

/// Distribution of the sensor noise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum NoiseKind {
    /// White Gaussian with standard deviation SIGMA.
    Gaussian,
    /// Uniform on [−SIGMA, SIGMA] (the paper's case 2).
    Uniform,
}

/// Integration scheme for Ω̇ → Ω.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum IntegratorArg {
    /// Trapezoidal rule (second order; the paper's default).
    Trapezoid,
    /// Fourth-order scheme on the samples.
    Cubic,
    /// Closed-form integral (sines, steps and constants only).
    Exact,
}

/// Flags of `gyrofree simulate`.
#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["paper", "profile"])))]
#[command(
    after_help = "Example:\n  gyrofree simulate --layout layout.csv --paper \
                        --motion motion.csv --data data.csv\n  gyrofree simulate --layout \
                        layout.csv --profile spin.toml --samples 5000 --dt 0.001 \
                        --initial-rate=-1,0,2 --noise 0.01 --seed 7 --motion m.csv --data d.csv"
)]
pub struct Args {
    /// Layout CSV (name,x,y,z,dx,dy,dz, optionally bias,scale).
    #[arg(long, value_name = "L.csv")]
    pub layout: PathBuf,
    /// The paper's 6×8 coefficient array (100 samples, dt = 1 s, Ω₀ = 0 unless flags say).
    #[arg(long)]
    pub paper: bool,
    /// A motion profile TOML (format: `formats` crate doc and docs/formats.md).
    #[arg(long, value_name = "P.toml")]
    pub profile: Option<PathBuf>,
    /// Number of samples.
    #[arg(long, value_name = "N", allow_hyphen_values = true, value_parser = crate::args::parse_count)]
    pub samples: Option<usize>,
    /// Sample interval, s.
    #[arg(long, value_name = "S", allow_hyphen_values = true, value_parser = crate::args::parse_positive)]
    pub dt: Option<f64>,
    /// Ω at the first sample, rad/s.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, value_parser = crate::args::parse_vec3)]
    pub initial_rate: Option<Vec3>,
    /// Integration scheme for Ω̇ → Ω.
    #[arg(long, value_enum)]
    pub integrator: Option<IntegratorArg>,
    /// Seed of every random draw (motion noise, sensor noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sensor noise level, m/s² (standard deviation, or half-width with --noise-kind uniform).
    #[arg(long, value_name = "SIGMA", allow_hyphen_values = true, value_parser = crate::args::parse_nonneg)]
    pub noise: Option<f64>,
    /// Distribution of the sensor noise.
    #[arg(long, value_enum, default_value = "gaussian")]
    pub noise_kind: NoiseKind,
    /// Output: the true motion CSV.
    #[arg(long, value_name = "motion.csv")]
    pub motion: PathBuf,
    /// Output: the sensor data CSV.
    #[arg(long, value_name = "data.csv")]
    pub data: PathBuf,
}

/// What `simulate` produced, for the demo and the tests.
pub struct Simulated {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// True motion.
    pub motion: Vec<kinematics::Motion>,
    /// Sensor data, one row per sample.
    pub data: Vec<Vec<f64>>,
}

/// Runs `gyrofree simulate`.
pub fn run(args: &Args) -> CliResult {
    let mut inputs = vec![("--layout", args.layout.as_path())];
    if let Some(p) = &args.profile {
        inputs.push(("--profile", p.as_path()));
    }
    let out = Outputs::new(
        &inputs,
        &[("--motion", &args.motion), ("--data", &args.data)],
    )?;
    let table = crate::plausible::read_layout(&args.layout)?;
    let (profile, mut opts) = match &args.profile {
        Some(p) => {
            let f = formats::read_profile(p)?;
            (f.profile, f.options)
        }
        None => (MotionProfile::paper(), MotionOptions::paper()),
    };
    if let Some(n) = args.samples {
        opts.samples = n;
    }
    if let Some(dt) = args.dt {
        opts.dt = dt;
    }
    if let Some(w) = args.initial_rate {
        opts.initial_rate = w;
    }
    if let Some(i) = args.integrator {
        opts.integrator = match i {
            IntegratorArg::Trapezoid => Integrator::Trapezoid,
            IntegratorArg::Cubic => Integrator::Cubic,
            IntegratorArg::Exact => Integrator::Exact,
        };
    }
    opts.seed = args.seed;
    let noise = match (args.noise, args.noise_kind) {
        (None, _) => SensorNoise::None,
        (Some(sigma), NoiseKind::Gaussian) => SensorNoise::Gaussian { sigma },
        (Some(half_width), NoiseKind::Uniform) => SensorNoise::Uniform { half_width },
    };
    let layout = &table.layout;
    // Streamed: one sample generated, checked and written at a time (constant memory for a
    // record of any length). Both files are committed only once every sample is written.
    let mut motion_stream = simgen::MotionStream::new(&profile, &opts).map_err(bad_input)?;
    let mut outputs = simgen::OutputStream::new(layout, noise, opts.seed).map_err(bad_input)?;
    let merr = write_error(&args.motion);
    let derr = write_error(&args.data);
    let mut mw = MotionWriter::new(out.create(&args.motion)?, &[]).map_err(&merr)?;
    let mut dw = DataWriter::new(out.create(&args.data)?, layout.names()).map_err(&derr)?;
    let mut row = vec![0.0; layout.len()];
    let samples = motion_stream.len();
    for sample in &mut motion_stream {
        let (t, m) = sample.map_err(bad_input)?;
        outputs.outputs_into(&m, &mut row).map_err(bad_input)?;
        mw.write(t, &m, &[]).map_err(&merr)?;
        dw.write(t, &row).map_err(&derr)?;
    }
    let mw = mw.finish().map_err(&merr)?;
    let dw = dw.finish().map_err(&derr)?;
    mw.commit()?;
    dw.commit()?;
    eprintln!(
        "simulated {} samples of {} sensors (dt = {} s): {} and {}",
        samples,
        layout.len(),
        formats::fmt_f64(opts.dt),
        args.motion.display(),
        args.data.display()
    );
    Ok(())
}

/// Generates the record and the sensor data in memory (for the demo: short records).
pub fn simulate(
    layout: &kinematics::Layout,
    profile: &MotionProfile,
    opts: &MotionOptions,
    noise: SensorNoise,
) -> CliResult<Simulated> {
    let record = simgen::generate_motion(profile, opts).map_err(bad_input)?;
    let mut outputs = simgen::OutputStream::new(layout, noise, opts.seed).map_err(bad_input)?;
    let data = record
        .motion
        .iter()
        .map(|m| {
            let mut row = vec![0.0; layout.len()];
            outputs.outputs_into(m, &mut row).map(|()| row)
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(bad_input)?;
    Ok(Simulated {
        t: record.t,
        motion: record.motion,
        data,
    })
}

/// Writes a motion CSV (the ten motion columns, no diagnostics), atomically.
pub fn write_motion(
    out: &Outputs,
    path: &Path,
    t: &[f64],
    motion: &[kinematics::Motion],
) -> CliResult {
    let err = write_error(path);
    let mut w = MotionWriter::new(out.create(path)?, &[]).map_err(&err)?;
    for (t, m) in t.iter().zip(motion) {
        w.write(*t, m, &[]).map_err(&err)?;
    }
    w.finish().map_err(&err)?.commit()
}

/// Writes the sensor data CSV (columns in layout order), atomically.
pub fn write_data(
    out: &Outputs,
    path: &Path,
    layout: &kinematics::Layout,
    sim: &Simulated,
) -> CliResult {
    let err = write_error(path);
    let mut w = DataWriter::new(out.create(path)?, layout.names()).map_err(&err)?;
    for (t, row) in sim.t.iter().zip(&sim.data) {
        w.write(*t, row).map_err(&err)?;
    }
    w.finish().map_err(&err)?.commit()
}
