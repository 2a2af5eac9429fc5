//! `gyrofree layout`: presets of the special arrangements and diagnostics of any layout.

use clap::Subcommand;

use crate::error::CliResult;

pub mod info;
pub mod preset;

/// The `layout` subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Write a preset arrangement as a layout CSV to stdout.
    Preset(preset::Args),
    /// Rank, conditioning, solution class and Cramér–Rao bounds of a layout.
    Info(info::Args),
}

/// Runs a `layout` subcommand.
pub fn run(cmd: &Command) -> CliResult {
    match cmd {
        Command::Preset(a) => preset::run(a),
        Command::Info(a) => info::run(a),
    }
}
