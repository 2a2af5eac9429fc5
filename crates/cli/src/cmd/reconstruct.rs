//! `gyrofree reconstruct`: σ_L, Ω̇ and Ω from the outputs of a known layout.

use crate::error::{CliResult, failure};

/// Flags of this command (filled in by its implementation).
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: &Args) -> CliResult {
    Err(failure("this command is not built yet"))
}
