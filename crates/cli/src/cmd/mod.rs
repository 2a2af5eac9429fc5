//! One module per command of CLI.md.

pub mod calibrate;
pub mod demo;
pub mod layout;
pub mod paper;
pub mod reconstruct;
pub mod simulate;
