//! Placeholder: filled in by the noise issue (#5).
