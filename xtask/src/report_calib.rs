//! Placeholder for the calib report (filled in by its issue).

use anyhow::{Result, bail};

/// Runs the report with its command-line arguments.
pub fn run(_args: &[String]) -> Result<()> {
    bail!("the calib report is not built yet")
}
