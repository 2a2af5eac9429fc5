//! Criterion bench of one-sensor calibration.
fn main() {}
