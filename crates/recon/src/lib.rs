//! Placeholder crate doc: the reconstruction helper replaces this with the math (paper pp. 11–14,
//! NOTES §4) and an example.

mod error;
mod solver;

pub mod crb;
pub mod linear;
pub mod ml;

pub use error::ReconError;
pub use solver::{Estimate, Options, Solver};
