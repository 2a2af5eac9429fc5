//! `gyrofree paper`: the paper's examples rerun, printed beside the paper's numbers, with the
//! figures as SVG. Each part lives in its own module.

use std::path::PathBuf;

use crate::error::{CliResult, failure};

pub mod ballistometer;
pub mod calibration;
pub mod reconstruction;

/// Flags of `gyrofree paper`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Example:\n  gyrofree paper --out out/paper")]
pub struct Args {
    /// Directory for the SVG figures (created if missing).
    #[arg(long, default_value = "out/paper")]
    pub out: PathBuf,
}

/// Runs every part in the paper's order.
pub fn run(args: &Args) -> CliResult {
    std::fs::create_dir_all(&args.out)
        .map_err(|e| failure(format!("cannot create {}: {e}", args.out.display())))?;
    calibration::run(&args.out)?;
    reconstruction::run(&args.out)?;
    ballistometer::run(&args.out)?;
    Ok(())
}
