//! `gyrofree demo`: the main job on an embedded default.

use crate::error::{CliResult, failure};

/// Flags of this command (filled in by its implementation).
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: &Args) -> CliResult {
    Err(failure("this command is not built yet"))
}
