//! Placeholder: this crate's doc arrives with its implementation.
