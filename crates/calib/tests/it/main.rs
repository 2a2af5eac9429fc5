//! Integration tests of the calibration: the paper's example, the derivation against an
//! independent route, property tests over random geometries, noise and uncertainty, errors.

mod common;
mod errors;
mod model;
mod monte_carlo;
mod paper;
mod properties;
