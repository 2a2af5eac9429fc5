//! `gyrofree simulate`: placeholder until its implementation lands.

use crate::error::{CliResult, failure};

/// Flags of this command.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: &Args) -> CliResult {
    Err(failure("this command is not built yet"))
}
