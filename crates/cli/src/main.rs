//! `gyrofree`: simulate, calibrate and reconstruct from arrays of linear accelerometers.
//!
//! The command-line contract (file formats, flags, exit codes) is `docs/cli.md`, with its
//! failure contract; this file only parses the command line and maps failures to one sentence
//! on stderr and an exit code (0 success, 2 bad input, 1 other failure). Each command lives in its own module under
//! `cmd/`.

mod args;
mod batch;
mod cmd;
mod error;
mod output;
mod pipeline;
mod plausible;
mod plot;
mod progress;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::error::CliResult;

/// Gyroscope-free IMU toolkit: simulate, calibrate and reconstruct rigid-body motion from
/// arrays of linear accelerometers.
#[derive(Parser, Debug)]
#[command(name = "gyrofree", version, about, long_about = None)]
#[command(after_help = "Example:\n  gyrofree demo --out out/demo")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate a motion and the outputs of a layout of accelerometers.
    Simulate(cmd::simulate::Args),
    /// Reconstruct σ_L, Ω̇ and Ω at every sample from the outputs of a known layout.
    Reconstruct(cmd::reconstruct::Args),
    /// Calibrate each sensor's position and direction from its output under a known motion.
    Calibrate(cmd::calibrate::Args),
    /// Calibrate a real array: gains and biases from still poses, the units' sampling clocks.
    CalibrateArray(cmd::calibrate_array::Args),
    /// Reconstruct Ω and compare it with a reference rate (a gyroscope).
    Evaluate(cmd::evaluate::Args),
    /// Layout presets and layout diagnostics.
    #[command(subcommand)]
    Layout(cmd::layout::Command),
    /// Reproduce the paper's examples as tables and SVG figures.
    Paper(cmd::paper::Args),
    /// The main job on an embedded default: simulate, calibrate, reconstruct, report and plot.
    Demo(cmd::demo::Args),
    /// SAE J211-1 CFC filter on every column of a CSV but t.
    Filter(cmd::filter::Args),
    /// Head-injury criteria (HIC15/36, BrIC, DAMAGE, peaks) of a motion CSV.
    Impact(cmd::impact::Args),
    /// Write a motion in another tool's format (ISO-MME).
    #[command(subcommand)]
    Export(cmd::export::Command),
    /// Read another tool's or device's files into gyrofree CSV files.
    #[command(subcommand)]
    Import(cmd::import::Command),
}

fn run(cli: Cli) -> CliResult {
    match cli.command {
        Command::Simulate(a) => cmd::simulate::run(&a),
        Command::Reconstruct(a) => cmd::reconstruct::run(&a),
        Command::Calibrate(a) => cmd::calibrate::run(&a),
        Command::CalibrateArray(a) => cmd::calibrate_array::run(&a),
        Command::Evaluate(a) => cmd::evaluate::run(&a),
        Command::Layout(c) => cmd::layout::run(&c),
        Command::Paper(a) => cmd::paper::run(&a),
        Command::Demo(a) => cmd::demo::run(&a),
        Command::Filter(a) => cmd::filter::run(&a),
        Command::Impact(a) => cmd::impact::run(&a),
        Command::Export(c) => cmd::export::run(&c),
        Command::Import(c) => cmd::import::run(&c),
    }
}

/// The allocator: mimalloc instead of the system's. A `reconstruct` of 100 000 samples touches
/// about 100 MB of fresh memory (the smoother's records, its gains, the output's text), and
/// with the system allocator every 4 KiB page of it was a page fault (24 800 a run, a quarter of
/// the CPU time as system time); mimalloc takes memory from the system in large regions and
/// keeps what is freed for reuse (270 faults a run), and the default `reconstruct` of the
/// bench-e2e file ran 15 % faster (docs/benchmarks.md, "End to end").
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    // Last resort of the failure contract: a panic is a bug, but the user still gets one
    // sentence and exit code 1, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        let what = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown cause".to_string());
        let what = what.lines().next().unwrap_or("").trim_end_matches('.');
        eprintln!("gyrofree: internal error ({what}); this is a bug, please report it");
        output::remove_temporaries();
        std::process::exit(1);
    }));
    // Ctrl-C, SIGTERM, SIGHUP: the outputs not yet finished are removed (their targets keep
    // what they had), then the conventional 128 + SIGINT.
    let _ = ctrlc::set_handler(|| {
        output::remove_temporaries();
        eprintln!("gyrofree: interrupted: the outputs not yet finished were removed");
        std::process::exit(130);
    });
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                // Help and version go to stdout as clap renders them.
                let _ = e.print();
                let code = if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                    2
                } else {
                    0
                };
                return ExitCode::from(code);
            }
            // Bad flags: one sentence (clap's first line), not clap's multi-line report.
            // Clap's report is the message, sometimes continued on indented lines (the missing
            // arguments), then a blank line and the usage; keep the message and its
            // continuation on one line.
            let text = e.render().to_string();
            let message: Vec<&str> = text
                .lines()
                .take_while(|l| !l.trim().is_empty() && !l.starts_with("Usage:"))
                .map(str::trim)
                .collect();
            let message = message.join(" ");
            let message = message.strip_prefix("error: ").unwrap_or(&message);
            eprintln!("gyrofree: {message} (see --help)");
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gyrofree: {}", e.message);
            ExitCode::from(e.code)
        }
    }
}
