//! The special arrangements as validated [`Layout`]s, with their dimensions as parameters.

use kinematics::{Layout, Sensor, Vec3};
use recon::Num;

/// Default ballistometer dimension `Rb`, m (the paper gives no numbers; a hand-sized flat case).
pub const DEFAULT_RB: f64 = 0.1;
/// Default ballistometer dimension `ab`, m.
pub const DEFAULT_AB: f64 = 0.03;
/// Default 3-2-2-2 arm length `L`, m.
pub const DEFAULT_ARM: f64 = 0.1;

/// Why a preset cannot be built with the dimensions given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PresetError {
    /// A dimension is NaN or infinite.
    #[error("the dimension {name} = {value} is not finite")]
    NonFinite {
        /// Which dimension (`Rb`, `ab`, `L`).
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The dimensions make the arrangement degenerate (rank of `H = [s c]` below 6).
    #[error("the {arrangement} with {detail} is degenerate: {reason}")]
    Degenerate {
        /// The arrangement.
        arrangement: &'static str,
        /// The dimensions, as text.
        detail: String,
        /// Why.
        reason: &'static str,
    },
}

fn finite(name: &'static str, value: f64) -> Result<(), PresetError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(PresetError::NonFinite { name, value })
    }
}

/// Nominal ballistometer geometry, slot `i` (0-based) being the paper's accelerometer `i + 1`:
/// `(position, unit direction)` (docs/notes.md §5). Every direction points into the triangle.
pub fn ballistometer_slots(rb: f64, ab: f64) -> [(Vec3, Vec3); 9] {
    let h = 0.5 * (rb + ab);
    let d = std::f64::consts::FRAC_1_SQRT_2;
    // Written out (rather than negated) so that no component is −0 in the CSV.
    let (x, y, z) = (
        Vec3::new(-1.0, 0.0, 0.0),
        Vec3::new(0.0, -1.0, 0.0),
        Vec3::new(0.0, 0.0, -1.0),
    );
    [
        (Vec3::new(0.0, rb, ab), y),
        (Vec3::new(rb, ab, 0.0), x),
        (Vec3::new(0.0, ab, rb), z),
        (Vec3::new(ab, 0.0, rb), z),
        (Vec3::new(ab, rb, 0.0), y),
        (Vec3::new(rb, 0.0, ab), x),
        (Vec3::new(0.0, h, h), Vec3::new(0.0, -d, -d)),
        (Vec3::new(h, 0.0, h), Vec3::new(-d, 0.0, -d)),
        (Vec3::new(h, h, 0.0), Vec3::new(-d, -d, 0.0)),
    ]
}

fn check_ballistometer(arrangement: &'static str, rb: f64, ab: f64) -> Result<(), PresetError> {
    finite("Rb", rb)?;
    finite("ab", ab)?;
    let detail = format!("Rb = {} m, ab = {} m", Num(rb), Num(ab));
    let scale = rb.abs().max(ab.abs());
    if ab == 0.0 || ab.abs() <= 1e-9 * scale {
        return Err(PresetError::Degenerate {
            arrangement,
            detail,
            reason: "ab = 0 puts every sensor's lever arm to zero, so angular acceleration is unobservable",
        });
    }
    if (rb - ab).abs() <= 1e-9 * scale {
        return Err(PresetError::Degenerate {
            arrangement,
            detail,
            reason: "Rb = ab puts three sensors on one point with coplanar directions",
        });
    }
    Ok(())
}

/// The ballistometer of the paper (Fig. 3, reconstructed in docs/notes.md §5): sensors `a1 … a9` in the
/// paper's numbering, so that eq. 24 holds with the paper's indices.
///
/// Needs `ab ≠ 0` and `Rb ≠ ab` (relative tolerance 1e-9), else [`PresetError::Degenerate`].
pub fn ballistometer(rb: f64, ab: f64) -> Result<Layout, PresetError> {
    check_ballistometer("ballistometer", rb, ab)?;
    let sensors = ballistometer_slots(rb, ab)
        .iter()
        .enumerate()
        .map(|(i, (p, d))| Sensor::new(format!("a{}", i + 1), *p, *d).expect("finite, unit"))
        .collect();
    Ok(Layout::new(sensors).expect("unique names"))
}

/// Names of the 3-2-2-2 sensors in slot order: `o<k>` at the origin along `k`, `<m><k>` at
/// `L e_m` along `k`.
pub const THREE_TWO_NAMES: [&str; 9] = ["ox", "oy", "oz", "xy", "xz", "yx", "yz", "zx", "zy"];

/// Nominal 3-2-2-2 geometry with arm `arm`, in the order of [`THREE_TWO_NAMES`]: a triaxial
/// cluster at the origin, and at `L e_m` the two sensors across axis `m`, all along `+e_k`.
pub fn three_two_slots(arm: f64) -> [(Vec3, Vec3); 9] {
    let e = [Vec3::x(), Vec3::y(), Vec3::z()];
    let o = Vec3::zeros();
    [
        (o, e[0]),
        (o, e[1]),
        (o, e[2]),
        (e[0] * arm, e[1]),
        (e[0] * arm, e[2]),
        (e[1] * arm, e[0]),
        (e[1] * arm, e[2]),
        (e[2] * arm, e[0]),
        (e[2] * arm, e[1]),
    ]
}

/// The 3-2-2-2 arrangement of Padgaonkar et al. (1979) with arm length `arm` (m), sensors named
/// as in [`THREE_TWO_NAMES`]. Needs `arm ≠ 0`.
pub fn three_two_two_two(arm: f64) -> Result<Layout, PresetError> {
    finite("L", arm)?;
    if arm == 0.0 {
        return Err(PresetError::Degenerate {
            arrangement: "3-2-2-2",
            detail: "L = 0 m".into(),
            reason: "every sensor sits at the origin, so angular acceleration is unobservable",
        });
    }
    let sensors = three_two_slots(arm)
        .iter()
        .zip(THREE_TWO_NAMES)
        .map(|((p, d), n)| Sensor::new(n, *p, *d).expect("finite, unit"))
        .collect();
    Ok(Layout::new(sensors).expect("unique names"))
}

/// The paper's "3-2-2-2" variant of the ballistometer (p. 15): sensors 1–6 as in
/// [`ballistometer`], sensors 7–9 moved to the origin and aligned with `+e_x, +e_y, +e_z`.
///
/// `H = [s c]` has rank 6 whenever `ab ≠ 0` (the origin triad fixes `σ_L`, and the six outer
/// sensors give `±ab` lever arms about each axis), so this is a valid 9-sensor layout for the
/// general solvers. Its reduced quadratic forms are neither circulant nor zero-diagonal (see
/// the crate docs), so neither closed form of this crate applies to it.
pub fn three_two_two_two_variant(rb: f64, ab: f64) -> Result<Layout, PresetError> {
    check_ballistometer("3-2-2-2 variant", rb, ab)?;
    let slots = ballistometer_slots(rb, ab);
    let origin = [Vec3::x(), Vec3::y(), Vec3::z()];
    let sensors = (0..9)
        .map(|i| {
            let (p, d) = if i < 6 {
                slots[i]
            } else {
                (Vec3::zeros(), origin[i - 6])
            };
            Sensor::new(format!("a{}", i + 1), p, d).expect("finite, unit")
        })
        .collect();
    Ok(Layout::new(sensors).expect("unique names"))
}
