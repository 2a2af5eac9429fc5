//! `gyrofree layout preset`: the special arrangements as layout CSV.

use crate::error::{CliResult, failure};

/// Flags of this command (filled in by its implementation).
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: &Args) -> CliResult {
    Err(failure("this command is not built yet"))
}
