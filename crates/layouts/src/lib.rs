//! Placeholder crate doc: the layouts helper replaces this with the special arrangements
//! (paper pp. 14–16, NOTES §5) and an example.

use kinematics::Layout;
use recon::{Options, ReconError, Solver};

/// Builds the closed-form solver called `name` (`ballistometer`, `3-2-2-2`) for `layout`;
/// `None` when `name` is not a solver of this crate.
pub fn build_solver(
    name: &str,
    layout: &Layout,
    opts: &Options,
) -> Option<Result<Box<dyn Solver>, ReconError>> {
    let _ = (name, layout, opts);
    None
}
