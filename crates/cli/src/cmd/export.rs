//! `gyrofree export`: a motion as files of other tools. `export iso-mme` writes an ISO/TS 13499
//! test folder (`T.mme`, `Channel/T.chn`, `Channel/T.001`…) with nine channels: acceleration
//! at the point (AC, m/(s·s)), angular acceleration (AA, rad/(s·s)) and angular velocity
//! (AV, rad/s) in SAE J211 x, y, z, filtered per class like `gyrofree impact` (CFC 1000 → filter
//! letter A, CFC 60 → D) unless `--unfiltered` (letter 0).

use std::path::{Path, PathBuf};

use kinematics::Vec3;

use crate::error::{CliResult, bad_input};
use crate::output::{Outputs, write_all};

/// The export formats.
#[derive(clap::Subcommand, Debug)]
pub enum Command {
    /// An ISO/TS 13499 (ISO-MME) test folder of the head's channels.
    IsoMme(IsoMmeArgs),
}

/// Flags of `gyrofree export iso-mme`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  gyrofree export iso-mme --motion motion.csv --out T001 --test T001\n  \
                        gyrofree export iso-mme --motion m.csv --out out/T2 --test T2 \
                        --point 0.02,0,-0.05 --prefix 11HEAD0000H3"
)]
pub struct IsoMmeArgs {
    /// The motion CSV (layout frame).
    #[arg(long, value_name = "M.csv")]
    pub motion: PathBuf,
    /// The test folder to write (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The test name: it names the files (`T.mme`, `Channel/T.001`, …).
    #[arg(long, value_name = "T")]
    pub test: String,
    /// Title in the test header.
    #[arg(long, default_value = "")]
    pub title: String,
    /// The point (head CG) of the acceleration channels, layout frame, m.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, value_parser = crate::args::parse_vec3)]
    pub point: Option<Vec3>,
    /// The signed layout axes along J211 x, y, z (see `gyrofree impact --help`).
    #[arg(
        long,
        value_name = "AXES",
        default_value = "x,y,z",
        allow_hyphen_values = true
    )]
    pub axes: String,
    /// Write the channels unfiltered (filter letter 0).
    #[arg(long)]
    pub unfiltered: bool,
    /// Use the ISO 6487 design constant 25/12.
    #[arg(long)]
    pub iso: bool,
    /// First 12 characters of every channel code: test object, position, main location,
    /// fine locations 1–3.
    #[arg(long, default_value = "11HEAD000000")]
    pub prefix: String,
}

/// Runs `gyrofree export`.
pub fn run(cmd: &Command) -> CliResult {
    match cmd {
        Command::IsoMme(a) => iso_mme(a),
    }
}

fn iso_mme(args: &IsoMmeArgs) -> CliResult {
    let opts =
        crate::cmd::impact::options(args.point, &args.axes, args.unfiltered, args.iso, None)?;
    // Check names before reading anything.
    impact::isomme::write_test(&args.test, "", &[])
        .map_err(|e| bad_input(format!("--test: {e}")))?;
    impact::isomme::channel_code(&args.prefix, "AC", 'X', 'A')
        .map_err(|e| bad_input(format!("--prefix: {e}")))?;
    let m = crate::plausible::read_motion(&args.motion)?;
    let ch = impact::criteria::channels(&m.t, &m.motion, &opts)
        .map_err(|e| bad_input(format!("{}: {e}", args.motion.display())))?;
    let (ca, cr) = if opts.filter {
        (Some(opts.cfc_accel), Some(opts.cfc_rate))
    } else {
        (None, None)
    };
    let channels = impact::isomme::motion_channels(&ch, &args.prefix, ca, cr)
        .map_err(|e| bad_input(format!("{}: {e}", args.motion.display())))?;
    let title = if args.title.is_empty() {
        format!("gyrofree export of {}", args.motion.display())
    } else {
        args.title.clone()
    };
    let files = impact::isomme::write_test(&args.test, &title, &channels)
        .map_err(|e| bad_input(e.to_string()))?;
    let targets: Vec<PathBuf> = files.iter().map(|(p, _)| args.out.join(p)).collect();
    let outs: Vec<(&str, &Path)> = targets.iter().map(|p| ("--out", p.as_path())).collect();
    let writer = Outputs::new(&[("--motion", &args.motion)], &outs)?;
    std::fs::create_dir_all(args.out.join("Channel"))
        .map_err(|e| bad_input(format!("cannot create {}: {e}", args.out.display())))?;
    for ((_, text), target) in files.iter().zip(&targets) {
        write_all(&writer, target, text.as_bytes())?;
    }
    eprintln!(
        "wrote ISO-MME test {} ({} channels of {} samples, {}) to {}",
        args.test,
        channels.len(),
        m.t.len(),
        if opts.filter {
            "CFC 1000 / CFC 60"
        } else {
            "unfiltered"
        },
        args.out.display()
    );
    Ok(())
}
