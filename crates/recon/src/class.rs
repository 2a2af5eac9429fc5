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
//! N here is the number of *independent* sensors, the rank of `[H G]`: a sensor's noise-free
//! output is its row of `[H G]` times `(σ_L, Ω̇, Ω Ωᵀ's six entries)`, so a sensor whose row is a
//! combination of others' rows (the same position and direction as another, under a second
//! name) repeats what they measure and adds no equation, only averaging of the noise. For a
//! generic layout the rank is `min(N, 12)` and the class is that of N; a layout of ten sensors
//! with one repeated is classified as the nine it has.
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
    /// Whether one sample determines `Ω` (up to sign and branch): 9 or more independent
    /// sensors (rank of `[H G]`, module doc) and `H` of rank 6. The Cramér–Rao bound exists only
    /// then.
    pub resolves_rate: bool,
}

/// Why the Cramér–Rao bound is not given where [`LayoutClass::resolves_rate`] is false.
pub const NO_BOUND: &str =
    "not available (needs 9 independent sensors, rank [H G] >= 9, and H of rank 6)";

/// The number of independent sensors of `layout`: the rank of `[H G]` (module doc); `N` itself
/// for a generic layout of up to 12 sensors.
pub fn independent_sensors(layout: &Layout) -> Result<usize, ReconError> {
    Ok(conditioning(
        &crate::linear::system_matrix(layout),
        "the 12-column system [H G]",
    )?
    .rank)
}

/// The sensors that repeat an earlier one, `(later, earlier)` in layout order: the same
/// position (to 1e-9 of the layout's size) and the same or the opposite direction (to 1e-9),
/// so that its output is the earlier one's or its negative. Each later sensor is listed once.
pub fn repeats(layout: &Layout) -> Vec<(usize, usize)> {
    let s = layout.sensors();
    let size = s
        .iter()
        .map(|x| x.position().amax())
        .fold(0.0f64, f64::max)
        .max(f64::MIN_POSITIVE);
    let mut out = Vec::new();
    for j in 1..s.len() {
        let (rj, dj) = (s[j].position(), s[j].direction().normalize());
        if let Some(k) = (0..j).find(|&k| {
            let dk = s[k].direction().normalize();
            (s[k].position() - rj).amax() <= 1e-9 * size
                && ((dk - dj).amax() <= 1e-9 || (dk + dj).amax() <= 1e-9)
        }) {
            out.push((j, k));
        }
    }
    out
}

/// Whether some of `rows` sensors repeat others' equations: fewer independent ones than rows
/// and than the twelve unknowns, which cap the rank of any layout of more than twelve.
fn some_repeat(rows: usize, independent: usize) -> bool {
    independent < rows.min(12)
}

/// `"N sensors"`, or `"N sensors, of which k independent"` where some repeat others' equations.
pub(crate) fn count_sensors(rows: usize, independent: usize) -> String {
    if some_repeat(rows, independent) {
        format!("{rows} sensors, of which {independent} independent")
    } else {
        format!("{rows} sensors")
    }
}

/// Refuses `layout` for the per-sample solver `solver` unless it has 9 independent sensors
/// (rank `[H G]` ≥ 9): with fewer, one sample's equations leave a curve of `Ω` that fit them
/// exactly, and a per-sample solver started on it would stay somewhere on that curve. Returns
/// the number of independent sensors.
pub(crate) fn require_rate_resolved(layout: &Layout, solver: &str) -> Result<usize, ReconError> {
    let independent = independent_sensors(layout)?;
    if independent < 9 {
        return Err(ReconError::RankDeficient {
            matrix: "12-column system [H G]".into(),
            rank: independent,
            need: 9,
            reason: format!(
                "{}, and a sensor whose output is a combination of others' (such as one listed \
                 twice) adds no equation: one sample does not determine Ω, so the {solver} solver \
                 cannot serve this layout (the smoother and the filter integrate Ω̇ instead)",
                count_sensors(layout.len(), independent)
            ),
        });
    }
    Ok(independent)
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
    // The independent sensors (module doc): N itself for a generic layout.
    let independent = g.rank;
    // Fewer independent sensors than rows ([`some_repeat`]), or exact repeats named.
    let pairs = repeats(layout);
    let names = layout.sensors();
    let mut listed: Vec<String> = pairs
        .iter()
        .take(3)
        .map(|&(j, k)| format!("'{}' repeats '{}'", names[j].name(), names[k].name()))
        .collect();
    if pairs.len() > 3 {
        listed.push(format!("{} more", pairs.len() - 3));
    }
    let listed = listed.join(", ");
    let count = if some_repeat(n, independent) {
        let why = if pairs.is_empty() {
            "the outputs of the others are combinations of theirs, such as a sensor listed \
             twice"
                .to_string()
        } else {
            format!("{listed}: the same position and the same or the opposite direction")
        };
        format!("N = {n}, of which {independent} independent (rank of [H G]; {why})")
    } else if !pairs.is_empty() {
        format!("N = {n} ({listed}: noise averaged, no equation added)")
    } else {
        format!("N = {n}")
    };
    let sentence = if h.rank < 6 {
        format!(
            "none: H has rank {} < 6, so σ_L and Ω̇ cannot be separated from the outputs",
            h.rank
        )
    } else {
        match independent {
            0..=6 => format!("none: {count}: no equation is left for Ω"),
            7 | 8 => format!(
                "{count}: fewer equations than the three unknowns of Ω; one sample does not \
                 determine Ω (integrate Ω̇ instead)"
            ),
            9 => format!(
                "{count}: three quadratics in Ω, up to four ± branch pairs per sample, and a cone \
                 of singular directions of Ω; the branch must come from history"
            ),
            10 | 11 => format!(
                "{count}: more equations than unknowns; Ω is unique up to sign (the sign comes \
                 from history){}",
                if independent == 10 {
                    "; most 10-sensor layouts still have isolated singular directions of Ω"
                } else {
                    ""
                }
            ),
            _ => format!(
                "{count}: Ω unique up to sign; the linear solver also applies (exact without \
                 noise, far above the bound with it)"
            ),
        }
    };
    Ok(LayoutClass {
        sensors: n,
        resolves_rate: h.rank == 6 && independent >= 9,
        h,
        system: g,
        linear_note,
        sentence,
    })
}
