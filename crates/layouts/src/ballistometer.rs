//! The ballistometer closed form (paper eq. 24, docs/notes.md §5): `Ω` from the three squared cross
//! products with its four branches, `Ω̇` and `σ_L` from sums and differences of paired sensors.

use std::f64::consts::FRAC_1_SQRT_2;

use kinematics::{Layout, Mat3, Motion, Vec3};
use recon::{Estimate, Num, Options, ReconError, Solver};

use crate::matching::{
    ARRANGEMENT_TOL, SlotMap, check_options, not_this, parallel_sign, time_step,
};
use crate::presets::ballistometer_slots;

const NAME: &str = "ballistometer";

/// `1/√3`.
const FRAC_1_SQRT_3: f64 = 0.577_350_269_189_625_8;
/// `r₁ = [0 1 −1]/√2`.
const R1: Vec3 = Vec3::new(0.0, FRAC_1_SQRT_2, -FRAC_1_SQRT_2);
/// `u₂ = n × r₁ = [−2 1 1]/√6`.
const U2: Vec3 = Vec3::new(-2.0 * FRAC_1_SQRT_6, FRAC_1_SQRT_6, FRAC_1_SQRT_6);
/// `n = [1 1 1]/√3`.
const N: Vec3 = Vec3::new(FRAC_1_SQRT_3, FRAC_1_SQRT_3, FRAC_1_SQRT_3);
/// `1/√6`.
const FRAC_1_SQRT_6: f64 = 0.408_248_290_463_863;

/// The in-plane unit vectors `r₁, r₂, r₃` of eq. 24 (at 0°, 120°, 240° in the plane normal to
/// `n = [1 1 1]/√3`; they sum to zero).
pub fn r_vectors() -> [Vec3; 3] {
    let d = FRAC_1_SQRT_2;
    [
        Vec3::new(0.0, d, -d),
        Vec3::new(-d, 0.0, d),
        Vec3::new(d, -d, 0.0),
    ]
}

/// The normal `n = [1 1 1]/√3` of the ballistometer's plane.
pub fn normal() -> Vec3 {
    Vec3::new(1.0, 1.0, 1.0) / 3f64.sqrt()
}

/// The left-hand sides of eq. 24: `q_i = (r_i × Ω)²`.
pub fn squared_cross(omega: &Vec3) -> [f64; 3] {
    r_vectors().map(|r| r.cross(omega).norm_squared())
}

/// The right-hand sides of eq. 24 from the nine ideal readings `p` in the paper's numbering
/// (`p[0]` is accelerometer 1): `(p₁ + p₃ − √2 p₇, p₄ + p₆ − √2 p₈, p₂ + p₅ − √2 p₉)/(Rb − ab)`.
pub fn eq24(p: &[f64; 9], rb: f64, ab: f64) -> [f64; 3] {
    let s2 = std::f64::consts::SQRT_2;
    let k = 1.0 / (rb - ab);
    [
        (p[0] + p[2] - s2 * p[6]) * k,
        (p[3] + p[5] - s2 * p[7]) * k,
        (p[1] + p[4] - s2 * p[8]) * k,
    ]
}

/// The two roots, larger first, of `3X² − 2(Σq)X + (2Σ_{i<j} q_i q_j − Σq_i²) = 0` for
/// `X = |Ω|²` (docs/notes.md §5). The discriminant is `8 Σ_{i<j}(q_i − q_j)² ≥ 0`, so both are real;
/// on consistent data the larger is `|Ω|²` and the smaller is `(n·Ω)²` (see the crate docs).
pub fn x_roots(q: &[f64; 3]) -> [f64; 2] {
    let sum = q[0] + q[1] + q[2];
    let d2 = ((q[0] - q[1]).powi(2) + (q[1] - q[2]).powi(2) + (q[2] - q[0]).powi(2)) / 2.0;
    let root = 2.0 * d2.sqrt();
    [(sum + root) / 3.0, (sum - root) / 3.0]
}

/// `Ω` from the three `q_i` of eq. 24, up to its four branches `±v ± w n`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateBranches {
    /// The in-plane part `v` of the principal branch (angle in `(−π/2, π/2]` from `r₁`).
    pub in_plane: Vec3,
    /// The normal component `w = |n·Ω| ≥ 0`.
    pub normal: f64,
    /// `(n·Ω)²` before clamping: negative means the `q_i` are not the squared cross products
    /// of any real `Ω` (noise), and `normal` was set to 0, the nearest admissible value.
    pub normal_squared: f64,
}

impl RateBranches {
    /// Solves eq. 24 for `Ω` in closed form. With `q_i = (r_i × Ω)² = |Ω|² − (r_i·Ω)²` and
    /// `Ω = v + w n`, the `q_i` are `q̄ − B cos(2θ_i − 2φ)` for `v = √(2B)(cos φ r₁ + sin φ u₂)`:
    /// the mean `q̄` and the second harmonic `(C, S)` of the three readings give `B = |v|²/2`,
    /// `2φ` and `w² = q̄ − B`.
    ///
    /// No trigonometry: with `(x, y) = (−C, −S) = B(cos 2φ, sin 2φ)`, the half-angle identities
    /// give `√(2B) cos φ = √(B + x)` and `√(2B) sin φ = y/√(B + x)` (for `x ≥ 0`; for `x < 0`,
    /// where `B + x` cancels, `√(2B) sin φ = ±√(B − x)` with the sign of `y` and
    /// `√(2B) cos φ = |y|/√(B − x)`). `cos φ ≥ 0` and the sign of `sin φ` follows `y` (a
    /// signed zero included), so `φ` is `atan2(y, x)/2 ∈ [−π/2, π/2]` as before.
    pub fn solve(q: &[f64; 3]) -> Self {
        let mean = (q[0] + q[1] + q[2]) / 3.0;
        let c = (2.0 / 3.0) * (q[0] - 0.5 * (q[1] + q[2]));
        let s = (q[2] - q[1]) * FRAC_1_SQRT_3;
        // √(C² + S²), through `hypot` only where the squares could overflow or underflow.
        let big = c.abs().max(s.abs());
        let b = if (1e-150..1e150).contains(&big) {
            (c * c + s * s).sqrt()
        } else {
            c.hypot(s)
        };
        let (x, y) = (-c, -s);
        // (√(2B) cos φ, √(2B) sin φ): the in-plane coordinates of v along r₁ and u₂.
        let (along_r1, along_u2) = if b > 0.0 {
            if x >= 0.0 {
                let k = (b + x).sqrt();
                (k, y / k)
            } else {
                let k = (b - x).sqrt();
                (y.abs() / k, k.copysign(y))
            }
        } else {
            (0.0, 0.0)
        };
        let v = R1 * along_r1 + U2 * along_u2;
        let w2 = mean - b;
        Self {
            in_plane: v,
            normal: w2.max(0.0).sqrt(),
            normal_squared: w2,
        }
    }

    /// The four candidates `[v + w n, v − w n, −v + w n, −v − w n]`; the first is the branch
    /// taken by the first-sample rule without an initial rate.
    pub fn candidates(&self) -> [Vec3; 4] {
        let (v, w) = (self.in_plane, N * self.normal);
        [v + w, v - w, -v + w, -v - w]
    }

    /// Number of distinct real branches: 4, or 2 when `v = 0` or `w = 0`, or 1 when `Ω = 0`.
    pub fn count(&self) -> usize {
        let v = self.in_plane.norm() > 0.0;
        let w = self.normal > 0.0;
        match (v, w) {
            (true, true) => 4,
            (false, false) => 1,
            _ => 2,
        }
    }

    /// Distance from a branch to the nearest other one: `2 min(|v|, w)` (the mirror image in
    /// the plane is `2w` away, the mirrored negative `2|v|`, the negative `2|Ω|`).
    pub fn separation(&self) -> f64 {
        match self.count() {
            1 => f64::INFINITY,
            2 => 2.0 * self.in_plane.norm().max(self.normal),
            _ => 2.0 * self.in_plane.norm().min(self.normal),
        }
    }
}

/// The three pairs of parallel sensors in axis order, as slots `(a, b)` (0-based paper
/// numbers): 2–6 along `x`, 1–5 along `y`, 3–4 along `z`. Half their sum is the field at the
/// midpoint, their difference the field's change along `d = r_a − r_b`.
const PAIRS: [(usize, usize); 3] = [(1, 5), (0, 4), (2, 3)];

/// One pair of [`PAIRS`]: its separation and midpoint.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Pair {
    d: Vec3,
    mid: Vec3,
}

/// `(Rb, ab, worst residual, slot → sensor index, slot sign)` of one assignment.
type Fit = (f64, f64, f64, [usize; 9], [f64; 9]);

/// The ballistometer geometry recognised in a layout: its dimensions and the slot of every
/// sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct BallistometerGeometry {
    /// Dimension `Rb`, m.
    pub rb: f64,
    /// Dimension `ab`, m.
    pub ab: f64,
    map: SlotMap,
    n: usize,
    pairs: [Pair; 3],
    /// Inverse of the 3×3 map `Ω̇ ↦ (Ω̇·(d_k × e_k))_k` of the three pair differences.
    diff_inv: Mat3,
}

impl BallistometerGeometry {
    /// Recognises the ballistometer in `layout` (any order and names, each direction up to its
    /// sign), fitting `Rb` and `ab` by least squares to the 27 position coordinates. Refuses with
    /// [`ReconError::NotThisArrangement`] a layout that is off by more than
    /// [`ARRANGEMENT_TOL`] in direction (rad) or in position (relative to
    /// `max(|Rb|, |ab|)`), and one whose `ab` or `Rb − ab` vanishes.
    pub fn identify(layout: &Layout) -> Result<Self, ReconError> {
        if layout.len() != 9 {
            return Err(not_this(
                NAME,
                format!("it has {} sensors, a ballistometer has 9", layout.len()),
            ));
        }
        // Direction classes: axis x, y, z (two sensors each), then the three diagonals.
        let d = FRAC_1_SQRT_2;
        let classes = [
            Vec3::x(),
            Vec3::y(),
            Vec3::z(),
            Vec3::new(0.0, d, d),
            Vec3::new(d, 0.0, d),
            Vec3::new(d, d, 0.0),
        ];
        // Slots of each class (0-based paper numbers): x → 2, 6; y → 1, 5; z → 3, 4; 7; 8; 9.
        let class_slots: [&[usize]; 6] = [&[1, 5], &[0, 4], &[2, 3], &[6], &[7], &[8]];
        let mut members: [Vec<(usize, f64)>; 6] = Default::default();
        for (j, s) in layout.sensors().iter().enumerate() {
            let found = classes
                .iter()
                .enumerate()
                .find_map(|(c, u)| parallel_sign(&s.direction(), u).map(|sg| (c, sg)));
            match found {
                // Nominal directions point inward, along −u.
                Some((c, sg)) => members[c].push((j, -sg)),
                None => {
                    return Err(not_this(
                        NAME,
                        format!(
                            "sensor '{}' has direction {:?}, not along an axis or a face diagonal",
                            s.name(),
                            s.direction().as_slice()
                        ),
                    ));
                }
            }
        }
        for (c, m) in members.iter().enumerate() {
            if m.len() != class_slots[c].len() {
                return Err(not_this(
                    NAME,
                    format!(
                        "{} sensors are along {:?}, the arrangement has {}",
                        m.len(),
                        classes[c].as_slice(),
                        class_slots[c].len()
                    ),
                ));
            }
        }
        // Positions are linear in (Rb, ab): p_i = Rb U_i + ab V_i.
        let unit_rb = ballistometer_slots(1.0, 0.0).map(|s| s.0);
        let unit_ab = ballistometer_slots(0.0, 1.0).map(|s| s.0);
        let mut best: Option<Fit> = None;
        for swap in 0..8u32 {
            let mut index = [0usize; 9];
            let mut sign = [0.0f64; 9];
            for (c, slots) in class_slots.iter().enumerate() {
                let flip = c < 3 && (swap >> c) & 1 == 1;
                for (k, &slot) in slots.iter().enumerate() {
                    let (j, sg) = members[c][if flip { 1 - k } else { k }];
                    index[slot] = j;
                    sign[slot] = sg;
                }
            }
            // Normal equations of the two-parameter fit (a 2×2 system, well conditioned since
            // U and V are independent patterns of 0/1/½ entries).
            let (mut uu, mut uv, mut vv, mut up, mut vp) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for i in 0..9 {
                let p = layout.sensors()[index[i]].position();
                uu += unit_rb[i].dot(&unit_rb[i]);
                uv += unit_rb[i].dot(&unit_ab[i]);
                vv += unit_ab[i].dot(&unit_ab[i]);
                up += unit_rb[i].dot(&p);
                vp += unit_ab[i].dot(&p);
            }
            let det = uu * vv - uv * uv;
            let rb = (vv * up - uv * vp) / det;
            let ab = (uu * vp - uv * up) / det;
            let resid = (0..9)
                .map(|i| {
                    let p = layout.sensors()[index[i]].position();
                    (p - unit_rb[i] * rb - unit_ab[i] * ab).amax()
                })
                .fold(0.0, f64::max);
            if best.as_ref().is_none_or(|b| resid < b.2) {
                best = Some((rb, ab, resid, index, sign));
            }
        }
        let (rb, ab, resid, index, sign) = best.expect("eight assignments tried");
        let size = rb.abs().max(ab.abs());
        if resid.is_nan() || resid > ARRANGEMENT_TOL * size {
            return Err(not_this(
                NAME,
                format!(
                    "the best fit (Rb = {rb:.6} m, ab = {ab:.6} m) misses a sensor position by \
                     {resid:.3e} m, more than {ARRANGEMENT_TOL:e} of the size"
                ),
            ));
        }
        if ab.abs() <= ARRANGEMENT_TOL * size || (rb - ab).abs() <= ARRANGEMENT_TOL * size {
            return Err(ReconError::RankDeficient {
                matrix: "H = [s c]".into(),
                rank: 5,
                need: 6,
                reason: format!(
                    "a ballistometer with Rb = {} m, ab = {} m is degenerate (needs ab ≠ 0, Rb ≠ ab)",
                    Num(rb),
                    Num(ab)
                ),
            });
        }
        // The general solvers' rule on H = [s c] (rank 6, condition ≤ MAX_CONDITION): a
        // ballistometer of 1e-300 m had passed the checks above and panicked inverting the
        // pairs' matrix (det −2ab³ = 0 in floating point).
        recon::Elimination::new(layout)?;
        Self::from_parts(rb, ab, SlotMap::new(layout, index, sign), layout.len())
    }

    fn from_parts(rb: f64, ab: f64, map: SlotMap, n: usize) -> Result<Self, ReconError> {
        let slots = ballistometer_slots(rb, ab);
        let pairs = PAIRS.map(|(a, b)| Pair {
            d: slots[a].0 - slots[b].0,
            mid: (slots[a].0 + slots[b].0) * 0.5,
        });
        let e = [Vec3::x(), Vec3::y(), Vec3::z()];
        let rows: Vec<_> = (0..3)
            .map(|k| pairs[k].d.cross(&e[k]).transpose())
            .collect();
        let diff = Mat3::from_rows(&rows);
        // The rows are ab·(−1,−1,0)-type patterns; det = −2ab³ ≠ 0 for ab ≠ 0.
        let diff_inv = diff
            .try_inverse()
            .ok_or_else(|| ReconError::IllConditioned {
                matrix: "the ballistometer's pair matrix".into(),
                cond: f64::INFINITY,
                limit: recon::MAX_CONDITION,
            })?;
        Ok(Self {
            rb,
            ab,
            map,
            n,
            pairs,
            diff_inv,
        })
    }

    /// The ideal readings `p₁ … p₉` (paper numbering, along the nominal inward directions) of
    /// one sample of raw outputs in layout order.
    pub fn ideal_readings(&self, y: &[f64]) -> Result<[f64; 9], ReconError> {
        self.map.ideal(self.n, y)
    }

    /// The right-hand sides of eq. 24, `(r_i × Ω)²`, from the raw outputs in layout order.
    pub fn squared_cross(&self, y: &[f64]) -> Result<[f64; 3], ReconError> {
        Ok(eq24(&self.ideal_readings(y)?, self.rb, self.ab))
    }

    /// `Ω̇` given `Ω`: for each pair, `Ω̇·(d × e_k) = −(p_a − p_b) − e_k·(Ω × (Ω × d))`; a fixed
    /// linear combination of outputs plus products of `Ω` (even in `Ω`).
    pub fn ang_accel(&self, p: &[f64; 9], omega: &Vec3) -> Vec3 {
        // Ω × (Ω × d) = Ω (Ω·d) − d |Ω|²: only the pair's axis component is needed.
        let w2 = omega.norm_squared();
        let mut rhs = [0.0; 3];
        for (k, ((a, b), q)) in PAIRS.into_iter().zip(&self.pairs).enumerate() {
            rhs[k] = -(p[a] - p[b]) - (omega[k] * omega.dot(&q.d) - q.d[k] * w2);
        }
        self.diff_inv * Vec3::from(rhs)
    }

    /// `Ω̇` of the two candidates `v + u` and `v − u` at once (the other two, their negatives,
    /// share them: [`Self::ang_accel`] is even in `Ω`). With `Ω = v ± u` the pair's product
    /// `Ω_k (Ω·d) − d_k |Ω|²` splits into an even part `v_k (v·d) + u_k (u·d) − d_k (|v|² + |u|²)`
    /// and an odd part `v_k (u·d) + u_k (v·d) − 2 d_k (v·u)`, so `Ω̇± = D⁻¹(lin − even) ∓ D⁻¹ odd`:
    /// the same algebra as two calls, its products formed once.
    fn ang_accel_pm(&self, p: &[f64; 9], v: &Vec3, u: &Vec3) -> (Vec3, Vec3) {
        let (vv, uu, vu) = (v.norm_squared(), u.norm_squared(), v.dot(u));
        let mut even = [0.0; 3];
        let mut odd = [0.0; 3];
        for (k, ((a, b), q)) in PAIRS.into_iter().zip(&self.pairs).enumerate() {
            let (vd, ud, dk) = (v.dot(&q.d), u.dot(&q.d), q.d[k]);
            even[k] = -(p[a] - p[b]) - (v[k] * vd + u[k] * ud - dk * (vv + uu));
            odd[k] = v[k] * ud + u[k] * vd - 2.0 * dk * vu;
        }
        let (e, o) = (
            self.diff_inv * Vec3::from(even),
            self.diff_inv * Vec3::from(odd),
        );
        (e - o, e + o)
    }

    /// `σ_L` given `Ω̇` and `Ω`: `σ_k = −(p_a + p_b)/2 − e_k·(Ω̇ × m + Ω × (Ω × m))` with `m`
    /// the pair's midpoint.
    pub fn accel(&self, p: &[f64; 9], ang_accel: &Vec3, omega: &Vec3) -> Vec3 {
        let w2 = omega.norm_squared();
        let mut out = [0.0; 3];
        for (k, ((a, b), q)) in PAIRS.into_iter().zip(&self.pairs).enumerate() {
            // Component k of Ω̇ × m + Ω × (Ω × m), with Ω × (Ω × m) = Ω (Ω·m) − m |Ω|².
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            let cross = ang_accel[i] * q.mid[j] - ang_accel[j] * q.mid[i];
            let f = cross + (omega[k] * omega.dot(&q.mid) - q.mid[k] * w2);
            out[k] = -(p[a] + p[b]) * 0.5 - f;
        }
        Vec3::from(out)
    }
}

/// The ballistometer solver: closed-form `Ω` branches from eq. 24, the branch tracked through
/// time, then `Ω̇` and `σ_L` in closed form.
///
/// Branch rule: every candidate `Ω_k` gets its own `Ω̇_k`; the candidate kept is the one nearest
/// to the trapezoidal prediction `Ω_prev + dt (Ω̇_prev + Ω̇_k)/2`. At the first sample it is the
/// one nearest to [`Options::initial_rate`]; without one, the principal branch
/// ([`RateBranches::candidates`]`[0]`: `n·Ω ≥ 0`, in-plane angle from `r₁` in `(−π/2, π/2]`),
/// so the sign of `Ω` and its mirror image in the plane are then conventions.
#[derive(Clone, Debug)]
pub struct BallistometerSolver {
    geometry: BallistometerGeometry,
    initial_rate: Option<Vec3>,
    previous: Option<(f64, Vec3, Vec3)>,
}

impl BallistometerSolver {
    /// Builds the solver for `layout`, refusing a layout that is not a ballistometer.
    pub fn new(layout: &Layout, opts: &Options) -> Result<Self, ReconError> {
        check_options(layout, opts)?;
        Ok(Self {
            geometry: BallistometerGeometry::identify(layout)?,
            initial_rate: opts.initial_rate,
            previous: None,
        })
    }

    /// The recognised geometry.
    pub fn geometry(&self) -> &BallistometerGeometry {
        &self.geometry
    }
}

impl Solver for BallistometerSolver {
    fn name(&self) -> &str {
        NAME
    }

    fn step(&mut self, t: f64, y: &[f64]) -> Result<Estimate, ReconError> {
        let dt = time_step(self.previous.map(|p| p.0), t)?;
        let g = &self.geometry;
        let p = g.ideal_readings(y)?;
        let branches = RateBranches::solve(&eq24(&p, g.rb, g.ab));
        // The candidates `[v + u, v − u, −(v − u), −(v + u)]` (`u = w n`, the order of
        // `RateBranches::candidates`). `Ω̇` is even in `Ω` (its Ω-terms are products): ±Ω
        // share it, so one paired solve serves the four.
        let (v, u) = (branches.in_plane, N * branches.normal);
        let (plus, minus) = (v + u, v - u);
        let (a_plus, a_minus) = g.ang_accel_pm(&p, &v, &u);
        // Squared distances (the same order as the distances, without the roots) to the
        // trapezoidal prediction `Ω₀ + (Ω̇₀ + Ω̇_k) dt/2` (`t₊`, `t₋` for the Ω̇ of `±(v + u)`
        // and `±(v − u)`), or to the initial rate: candidate `±c` is `|c ∓ t|²` away.
        let targets = match (self.previous, dt) {
            (Some((_, w0, a0)), Some(dt)) => {
                let h = dt / 2.0;
                Some((w0 + (a0 + a_plus) * h, w0 + (a0 + a_minus) * h))
            }
            _ => self.initial_rate.map(|w0| (w0, w0)),
        };
        let distances = targets.map_or([0.0; 4], |(tp, tm)| {
            [
                (plus - tp).norm_squared(),
                (minus - tm).norm_squared(),
                (minus + tm).norm_squared(),
                (plus + tp).norm_squared(),
            ]
        });
        // The first candidate wins ties, which makes the no-initial-rate rule the principal one.
        let mut best = 0;
        for k in 1..4 {
            if distances[k] < distances[best] {
                best = k;
            }
        }
        let (omega, ang_accel) = match best {
            0 => (plus, a_plus),
            1 => (minus, a_minus),
            2 => (-minus, a_minus),
            _ => (-plus, a_plus),
        };
        let accel = g.accel(&p, &ang_accel, &omega);
        self.previous = Some((t, omega, ang_accel));
        Ok(Estimate {
            motion: Motion::new(accel, ang_accel, omega),
            branches: branches.count(),
            separation: branches.separation(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::tests::numbers;

    /// The paired solve of the step against two plain solves of `ang_accel`, on random
    /// geometries, readings and candidates. The two routes group the same products
    /// differently, so they agree to rounding of the largest term: `|p|` and `|Ω|²` times the
    /// pair separation, through `D⁻¹` (norm about `1/ab`); 1e-12 of that leaves a hundred
    /// times the rounding of the dozen operations.
    #[test]
    fn paired_ang_accel_matches_two_solves() {
        let mut r = numbers(7);
        for _ in 0..2000 {
            let rb = 0.05 + 0.1 * r().abs();
            let ab = rb * (0.1 + 0.8 * r().abs());
            let layout = crate::presets::ballistometer(rb, ab).unwrap();
            let g = BallistometerGeometry::identify(&layout).unwrap();
            let p: [f64; 9] = std::array::from_fn(|_| 100.0 * r());
            let v = (R1 * r() + U2 * r()) * 30.0;
            let u = N * (30.0 * r());
            let (a_plus, a_minus) = g.ang_accel_pm(&p, &v, &u);
            let (b_plus, b_minus) = (g.ang_accel(&p, &(v + u)), g.ang_accel(&p, &(v - u)));
            let w2 = (v.norm() + u.norm()).powi(2);
            let scale = 1e-12 * (100.0 + w2 * rb) / ab;
            assert!((a_plus - b_plus).amax() <= scale, "{a_plus} {b_plus}");
            assert!((a_minus - b_minus).amax() <= scale, "{a_minus} {b_minus}");
        }
    }
}
