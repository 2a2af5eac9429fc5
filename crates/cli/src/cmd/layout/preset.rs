//! `gyrofree layout preset`: the special arrangements as layout CSV on stdout.
//!
//! The first line is a `#` comment naming the arrangement and its dimensions; the rest is a
//! layout file as `gyrofree` reads it. Geometry and numbering: crate `layouts`, `docs/layouts.md`.

use std::io::Write;

use clap::ValueEnum;
use recon::Num;

use crate::error::{CliResult, bad_input, failure};

/// The arrangements.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Preset {
    /// The paper's ballistometer (Fig. 3): nine sensors in the plane x + y + z = Rb + ab.
    Ballistometer,
    /// Padgaonkar's 3-2-2-2: a triad at the origin, two sensors at distance L on each axis.
    #[value(name = "3-2-2-2")]
    ThreeTwo,
    /// The paper's 3-2-2-2 variant: the ballistometer with sensors 7–9 moved to the origin.
    #[value(name = "3-2-2-2-variant")]
    Variant,
}

/// Flags of `gyrofree layout preset`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  gyrofree layout preset ballistometer --rb 0.1 --ab 0.03 > ball.csv\n  \
                        gyrofree layout preset 3-2-2-2 --arm 0.05 > padgaonkar.csv"
)]
pub struct Args {
    /// Which arrangement.
    #[arg(value_enum, value_name = "NAME")]
    pub preset: Preset,
    /// Ballistometer dimension Rb, m (sensor 1 sits at [0, Rb, ab]); default 0.1.
    #[arg(long, value_name = "M", allow_hyphen_values = true, value_parser = crate::args::parse_positive)]
    pub rb: Option<f64>,
    /// Ballistometer dimension ab, m; default 0.03.
    #[arg(long, value_name = "M", allow_hyphen_values = true, value_parser = crate::args::parse_positive)]
    pub ab: Option<f64>,
    /// 3-2-2-2 arm length L, m; default 0.1.
    #[arg(long, value_name = "M", allow_hyphen_values = true, value_parser = crate::args::parse_positive)]
    pub arm: Option<f64>,
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let (layout, comment) = match args.preset {
        Preset::Ballistometer | Preset::Variant => {
            if args.arm.is_some() {
                return Err(bad_input(
                    "--arm belongs to the 3-2-2-2 preset; the ballistometer takes --rb and --ab",
                ));
            }
            let rb = args.rb.unwrap_or(layouts::DEFAULT_RB);
            let ab = args.ab.unwrap_or(layouts::DEFAULT_AB);
            let (layout, name) = if args.preset == Preset::Ballistometer {
                (layouts::ballistometer(rb, ab), "ballistometer")
            } else {
                (
                    layouts::three_two_two_two_variant(rb, ab),
                    "3-2-2-2 variant",
                )
            };
            (
                layout.map_err(bad_input)?,
                format!("{name}, Rb = {} m, ab = {} m", Num(rb), Num(ab)),
            )
        }
        Preset::ThreeTwo => {
            if args.rb.is_some() || args.ab.is_some() {
                return Err(bad_input(
                    "--rb and --ab belong to the ballistometer presets; 3-2-2-2 takes --arm",
                ));
            }
            let arm = args.arm.unwrap_or(layouts::DEFAULT_ARM);
            (
                layouts::three_two_two_two(arm).map_err(bad_input)?,
                format!("3-2-2-2 (Padgaonkar), L = {} m", Num(arm)),
            )
        }
    };
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let write = |out: &mut std::io::StdoutLock| -> std::io::Result<()> {
        writeln!(out, "# {comment} (gyrofree layout preset)")?;
        formats::write_layout(out, &layout, false, None)?;
        out.flush()
    };
    write(&mut out).map_err(|e| failure(format!("cannot write the layout to stdout: {e}")))
}
