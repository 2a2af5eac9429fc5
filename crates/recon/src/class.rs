//! What one sample of a layout determines (docs/notes.md §4): the rank and condition number of
//! `H = [s c]` (N×6) and of the 12-column system `[H G]` of the linear solver, and the solution
//! class that follows from them and from N. `gyrofree layout info` prints it; the Python
//! bindings return it.
//!
//! - rank `H` < 6: `σ_L` and `Ω̇` cannot be separated from the outputs;
//! - N ≤ 6: no equation is left for `Ω`; N = 7, 8: fewer equations than unknowns of `Ω`;
//! - N = 9: three quadratics, up to four `±` branch pairs, a cone of singular directions;
//! - N = 10, 11: `Ω` unique up to sign; N ≥ 12 with rank `[H G]` = 12: the linear solver too.
//!
//! # Example
//! ```
//! let layout = simgen::random_layout(12, 0.3, 1);
//! let c = recon::class::classify(&layout).unwrap();
//! assert_eq!((c.h.rank, c.system.rank), (6, 12));
//! assert!(c.resolves_rate);
//! assert!(c.sentence.starts_with("N = 12: Ω unique up to sign"));
//! ```

use kinematics::Layout;

use crate::ReconError;
use crate::linalg::{Conditioning, conditioning, h_matrix};

/// The classification of a layout.
#[derive(Clone, Debug, PartialEq)]
pub struct LayoutClass {
    /// Number of sensors N.
    pub sensors: usize,
    /// Rank and condition number of `H = [s c]` (N×6).
    pub h: Conditioning,
    /// Rank and condition number of `[H G]` (N×12); for N < 12 the condition number covers the
    /// N singular values there are.
    pub system: Conditioning,
    /// Why the linear solver does not apply (`" (the linear solver needs N >= 12)"` …), empty
    /// when it does; written after the `[H G]` line by `layout info`.
    pub linear_note: &'static str,
    /// The solution class, one sentence (`"N = 9: three quadratics in Ω, …"`).
    pub sentence: String,
    /// Whether one sample determines `Ω` (up to sign and branch): N ≥ 9 and `H` of rank 6. The
    /// Cramér–Rao bound exists only then.
    pub resolves_rate: bool,
}

/// Classifies `layout`; an error only for a layout whose matrices cannot be factorised (a
/// non-finite entry).
pub fn classify(layout: &Layout) -> Result<LayoutClass, ReconError> {
    let n = layout.len();
    // Positions near the largest double overflow the matrices' products: named by the
    // largest position, not by the matrix entry that came out infinite.
    let overflow = |e: ReconError| match e {
        ReconError::NonFinite { what } => {
            let far = layout
                .sensors()
                .iter()
                .map(|s| s.position().amax())
                .fold(0.0, f64::max);
            ReconError::NonFinite {
                what: format!("{what}, from a position coordinate of {far:e} m (an overflow),"),
            }
        }
        other => other,
    };
    let h = conditioning(&h_matrix(layout), "H = [s, r × s]").map_err(overflow)?;
    let g = conditioning(
        &crate::linear::system_matrix(layout),
        "the 12-column system [H G]",
    )
    .map_err(overflow)?;
    let linear_note = if n < 12 {
        " (the linear solver needs N >= 12)"
    } else if g.rank < 12 {
        " (rank deficient: the linear solver refuses this layout)"
    } else {
        ""
    };
    let sentence = if h.rank < 6 {
        format!(
            "none: H has rank {} < 6, so σ_L and Ω̇ cannot be separated from the outputs",
            h.rank
        )
    } else {
        match n {
            0..=6 => "none: N <= 6 leaves no equation for Ω".to_string(),
            7 | 8 => format!(
                "N = {n}: fewer equations than the three unknowns of Ω; one sample does not \
                 determine Ω (integrate Ω̇ instead)"
            ),
            9 => "N = 9: three quadratics in Ω, up to four ± branch pairs per sample, and a cone \
                  of singular directions of Ω; the branch must come from history"
                .to_string(),
            10 | 11 => format!(
                "N = {n}: more equations than unknowns; Ω is unique up to sign (the sign comes \
                 from history){}",
                if n == 10 {
                    "; most 10-sensor layouts still have isolated singular directions of Ω"
                } else {
                    ""
                }
            ),
            _ if g.rank == 12 => format!(
                "N = {n}: Ω unique up to sign; the linear solver also applies (exact without \
                 noise, far above the bound with it)"
            ),
            _ => format!(
                "N = {n}: Ω unique up to sign; the 12-column system is rank deficient, so the \
                 linear solver does not apply"
            ),
        }
    };
    Ok(LayoutClass {
        sensors: n,
        resolves_rate: h.rank == 6 && n >= 9,
        h,
        system: g,
        linear_note,
        sentence,
    })
}
