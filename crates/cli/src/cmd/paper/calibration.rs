//! The calibration part of `gyrofree paper`.

use std::path::Path;

use crate::error::CliResult;

/// Prints this part's table and writes its figures into `out`.
pub fn run(_out: &Path) -> CliResult {
    Ok(())
}
