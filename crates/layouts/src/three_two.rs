//! The 3-2-2-2 closed form (Padgaonkar 1979, docs/notes.md §5): `σ_L` read off the origin triad, `Ω̇`
//! and the products `Ω_iΩ_j` as fixed differences of paired readings, and `Ω` by trapezoidal
//! integration of `Ω̇` corrected by the products (an iterated extended Kalman update).

use kinematics::{Layout, Mat3, Motion, Vec3};
use nalgebra::SMatrix;
use recon::{Estimate, Options, ReconError, Solver};

use crate::matching::{
    ARRANGEMENT_TOL, SlotMap, check_options, not_this, parallel_sign, time_step, zero_if_finite,
};

const NAME: &str = "3-2-2-2";

/// Noise (m/s², 1 σ) assumed for a sensor when [`Options::noise`] is absent or zero: exact data
/// are assumed, and this keeps the Kalman update well posed while letting the products decide
/// wherever they carry information.
pub const DEFAULT_NOISE: f64 = 1e-9;

type Mat39 = SMatrix<f64, 3, 9>;

/// Slot of the sensor at `L e_m` along `e_k` (`m ≠ k`), in the order of
/// [`THREE_TWO_NAMES`](crate::THREE_TWO_NAMES).
fn arm_slot(m: usize, k: usize) -> usize {
    match (m, k) {
        (0, 1) => 3,
        (0, 2) => 4,
        (1, 0) => 5,
        (1, 2) => 6,
        (2, 0) => 7,
        (2, 1) => 8,
        _ => unreachable!("arm sensors are across their axis"),
    }
}

/// The products `h(Ω) = (Ω_yΩ_z, Ω_zΩ_x, Ω_xΩ_y)` measured by the arrangement.
pub fn products(omega: &Vec3) -> Vec3 {
    Vec3::new(omega.y * omega.z, omega.z * omega.x, omega.x * omega.y)
}

/// The Jacobian of [`products`]; its determinant is `2 Ω_x Ω_y Ω_z`, so the products alone fix
/// `Ω` (up to sign) only where no component vanishes.
pub fn products_jacobian(omega: &Vec3) -> Mat3 {
    Mat3::new(
        0.0, omega.z, omega.y, omega.z, 0.0, omega.x, omega.y, omega.x, 0.0,
    )
}

/// The 3-2-2-2 geometry recognised in a layout: the arm length and the slot of every sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct ThreeTwoGeometry {
    /// Arm length `L`, m.
    pub arm: f64,
    map: SlotMap,
    n: usize,
    /// `1/2L`, the weight of the paired differences (once per layout, not per sample).
    half_inverse_arm: f64,
    /// Rows: `Ω̇_x, Ω̇_y, Ω̇_z` as combinations of the slot readings.
    w_ang_accel: Mat39,
    /// Rows: `Ω_yΩ_z, Ω_zΩ_x, Ω_xΩ_y`.
    w_products: Mat39,
}

impl ThreeTwoGeometry {
    /// Recognises the 3-2-2-2 arrangement in `layout` (any order and names, each direction up to
    /// its sign): three sensors at the origin along the three axes, and at `L e_m` two sensors
    /// along the other two axes, with one `L` for all arms. Refuses with
    /// [`ReconError::NotThisArrangement`] a layout off by more than
    /// [`ARRANGEMENT_TOL`] in direction (rad) or position (relative to
    /// `|L|`).
    pub fn identify(layout: &Layout) -> Result<Self, ReconError> {
        if layout.len() != 9 {
            return Err(not_this(
                NAME,
                format!("it has {} sensors, a 3-2-2-2 has 9", layout.len()),
            ));
        }
        let axes = [Vec3::x(), Vec3::y(), Vec3::z()];
        let size = layout
            .sensors()
            .iter()
            .map(|s| s.position().amax())
            .fold(0.0, f64::max);
        if size == 0.0 {
            return Err(not_this(NAME, "every sensor is at the origin"));
        }
        let mut index = [usize::MAX; 9];
        let mut sign = [0.0; 9];
        let mut arm_sum = 0.0;
        let mut arms = Vec::with_capacity(6);
        for (j, s) in layout.sensors().iter().enumerate() {
            let d = s.direction();
            let Some((k, sg)) = (0..3).find_map(|k| parallel_sign(&d, &axes[k]).map(|g| (k, g)))
            else {
                return Err(not_this(
                    NAME,
                    format!(
                        "sensor '{}' has direction {:?}, not along an axis",
                        s.name(),
                        d.as_slice()
                    ),
                ));
            };
            let p = s.position();
            let slot = if p.amax() <= ARRANGEMENT_TOL * size {
                k
            } else {
                let m = p.iamax();
                if m == k {
                    return Err(not_this(
                        NAME,
                        format!("sensor '{}' lies on the axis it measures along", s.name()),
                    ));
                }
                arm_sum += p[m];
                arms.push((j, m));
                arm_slot(m, k)
            };
            if index[slot] != usize::MAX {
                return Err(not_this(
                    NAME,
                    format!(
                        "sensors '{}' and '{}' fill the same place",
                        layout.sensors()[index[slot]].name(),
                        s.name()
                    ),
                ));
            }
            index[slot] = j;
            sign[slot] = sg;
        }
        let arm = arm_sum / 6.0;
        for &(j, m) in &arms {
            let p = layout.sensors()[j].position();
            let miss = (p - axes[m] * arm).amax();
            if miss.is_nan() || miss > ARRANGEMENT_TOL * arm.abs() {
                return Err(not_this(
                    NAME,
                    format!(
                        "sensor '{}' is {miss:.3e} m from its place at L = {arm:.6} m on the axis, \
                         more than {ARRANGEMENT_TOL:e} of L",
                        layout.sensors()[j].name()
                    ),
                ));
            }
        }
        // The general solvers' rule on H = [s c] (rank 6, condition ≤ MAX_CONDITION): an arm
        // of 1e-300 m had passed the checks above and given Ω̇ of 1e299 rad/s².
        recon::Elimination::new(layout)?;
        Ok(Self::from_parts(
            arm,
            SlotMap::new(layout, index, sign),
            layout.len(),
        ))
    }

    fn from_parts(arm: f64, map: SlotMap, n: usize) -> Self {
        let mut w_ang_accel = Mat39::zeros();
        let mut w_products = Mat39::zeros();
        let h = 1.0 / (2.0 * arm);
        for i in 0..3 {
            let (j, k) = ((i + 1) % 3, (i + 2) % 3);
            // u = A_k@j − A_k0 = L(Ω̇_i + Ω_jΩ_k), w = A_j@k − A_j0 = L(−Ω̇_i + Ω_jΩ_k).
            let (u_arm, w_arm) = (arm_slot(j, k), arm_slot(k, j));
            for (slot, a, b) in [(u_arm, h, h), (k, -h, -h), (w_arm, -h, h), (j, h, -h)] {
                w_ang_accel[(i, slot)] += a;
                w_products[(i, slot)] += b;
            }
        }
        Self {
            arm,
            map,
            n,
            half_inverse_arm: 0.5 / arm,
            w_ang_accel,
            w_products,
        }
    }

    /// The ideal readings in slot order ([`THREE_TWO_NAMES`](crate::THREE_TWO_NAMES)) along the
    /// nominal `+e_k` directions, from raw outputs in layout order.
    #[inline]
    pub fn ideal_readings(&self, y: &[f64]) -> Result<[f64; 9], ReconError> {
        self.map.ideal(self.n, y)
    }

    /// `(σ_L, Ω̇, (Ω_yΩ_z, Ω_zΩ_x, Ω_xΩ_y))` from the slot readings: all exact linear
    /// combinations, `Ω̇_i = (u − w)/2L`, `Ω_jΩ_k = (u + w)/2L` with `u = A_k@j − A_k0`,
    /// `w = A_j@k − A_j0` for `(i, j, k)` cyclic.
    pub fn linear_part(&self, p: &[f64; 9]) -> (Vec3, Vec3, Vec3) {
        // The rows of `w_ang_accel` and `w_products` have four entries ±h each (see
        // `from_parts`): written out instead of two dense 3×9 products.
        let h = self.half_inverse_arm;
        let mut ang_accel = Vec3::zeros();
        let mut prods = Vec3::zeros();
        for i in 0..3 {
            let (j, k) = ((i + 1) % 3, (i + 2) % 3);
            let u = p[arm_slot(j, k)] - p[k];
            let w = p[arm_slot(k, j)] - p[j];
            ang_accel[i] = h * (u - w);
            prods[i] = h * (u + w);
        }
        (Vec3::new(p[0], p[1], p[2]), ang_accel, prods)
    }
}

/// The 3-2-2-2 solver.
///
/// Per sample: `σ_L`, `Ω̇` and the products `z = (Ω_yΩ_z, Ω_zΩ_x, Ω_xΩ_y)` from
/// [`ThreeTwoGeometry::linear_part`]. Then `Ω` is predicted by the trapezoidal rule
/// `Ω⁻ = Ω_prev + dt (Ω̇_prev + Ω̇)/2`, with covariance grown by the noise of the two `Ω̇` and by
/// an estimate `dt³|Ω⃛|/12` of the rule's local error (`Ω⃛` from the second divided difference of
/// the `Ω̇` samples), and corrected by an iterated extended Kalman update (Gauss–Newton on the
/// weighted sum of the product residuals and the distance to the prediction). Where a component
/// of `Ω` is near zero the products' Jacobian is singular and the prediction decides; elsewhere
/// the products decide, and they remove the drift of the integral.
///
/// At the first sample `Ω` is [`Options::initial_rate`] (taken as exact). Without one, it is the
/// closed form of the products, `|Ω_x| = √|z₂z₃/z₁|` and cyclic, with the sign that makes the
/// largest component positive (a convention), components whose products are within noise of
/// zero starting at 0.
#[derive(Clone, Debug)]
pub struct ThreeTwoSolver {
    geometry: ThreeTwoGeometry,
    initial_rate: Option<Vec3>,
    cov_ang_accel: Sym3,
    cov_products: Mat3,
    /// `cov_products⁻¹`, the weight of the products in the update (once per layout).
    weight_products: Sym3,
    state: Option<State>,
}

#[derive(Clone, Copy, Debug)]
struct State {
    t: f64,
    omega: Vec3,
    cov: Sym3,
    ang_accel: Vec3,
    /// The divided difference `(Ω̇ − Ω̇_before)/dt` over the last interval, and that `dt`
    /// (the next sample's second divided difference reuses it: the same operands, so the
    /// same value as computing it again).
    before: Option<(Vec3, f64)>,
    /// The last update's first Gauss–Newton step was below [`NEAR_PRIOR`]: this one tries the
    /// shortcut near the prediction first (see [`ThreeTwoSolver::update`]).
    near: bool,
}

impl ThreeTwoSolver {
    /// Builds the solver for `layout`, refusing a layout that is not a 3-2-2-2.
    pub fn new(layout: &Layout, opts: &Options) -> Result<Self, ReconError> {
        check_options(layout, opts)?;
        let geometry = ThreeTwoGeometry::identify(layout)?;
        let sigma = match &opts.noise {
            Some(n) => geometry.map.noise(n),
            None => [DEFAULT_NOISE; 9],
        }
        .map(|s| s.max(DEFAULT_NOISE));
        let var =
            SMatrix::<f64, 9, 9>::from_diagonal(&nalgebra::SVector::<f64, 9>::from_fn(|i, _| {
                sigma[i] * sigma[i]
            }));
        let cov_ang_accel = geometry.w_ang_accel * var * geometry.w_ang_accel.transpose();
        let cov_products = geometry.w_products * var * geometry.w_products.transpose();
        // Positive definite: every slot has noise ≥ DEFAULT_NOISE and w_products has rank 3.
        let weight_products =
            cov_products
                .try_inverse()
                .ok_or_else(|| ReconError::IllConditioned {
                    matrix: "covariance of the rate products".into(),
                    cond: f64::INFINITY,
                    limit: 1e12,
                })?;
        Ok(Self {
            geometry,
            initial_rate: opts.initial_rate,
            cov_ang_accel: Sym3::from(&cov_ang_accel),
            cov_products,
            weight_products: Sym3::from(&weight_products),
            state: None,
        })
    }

    /// The recognised geometry.
    pub fn geometry(&self) -> &ThreeTwoGeometry {
        &self.geometry
    }

    /// The closed form of the products for the first sample (see the type's docs).
    fn guess_from_products(&self, z: &Vec3) -> Vec3 {
        let tau = Vec3::from_fn(|i, _| 3.0 * self.cov_products[(i, i)].sqrt());
        let big: [bool; 3] = std::array::from_fn(|i| z[i].abs() > tau[i]);
        let mut m = Vec3::from_fn(|i, _| {
            let (j, k) = ((i + 1) % 3, (i + 2) % 3);
            if big[i] {
                (z[j] * z[k] / z[i]).abs().sqrt()
            } else {
                0.0
            }
        });
        if m.amax() == 0.0 && big.iter().any(|b| *b) {
            // One product stands out, the third component is near zero: split it evenly.
            let i = z.iamax();
            let (j, k) = ((i + 1) % 3, (i + 2) % 3);
            m[j] = z[i].abs().sqrt();
            m[k] = m[j];
        }
        // Signs from the products: Ω_iΩ_j has the sign of z_k; the largest component positive.
        let lead = m.iamax();
        let mut w = m;
        for i in 0..3 {
            if i != lead {
                let k = 3 - i - lead;
                w[i] *= if z[k] < 0.0 { -1.0 } else { 1.0 };
            }
        }
        w
    }

    /// The correction of the prediction `(prior, cov)` by the products `z`: the maximum a
    /// posteriori `Ω` of `‖z − h(Ω)‖²_{R⁻¹} + ‖Ω − Ω⁻‖²_{P⁻⁻¹}` (an iterated extended Kalman
    /// update), found by Levenberg–Marquardt so that inconsistent products (noise, mounting
    /// errors) cannot make it diverge; the posterior covariance is the inverse Hessian.
    ///
    /// The loop ([`Correction::iterate`], as it was before this shortcut) takes damped steps
    /// (`λ = 1e-6` at first, a third of it after each accepted step, four times it after a
    /// rejected one) and stops at a step below 1e-12 of `1 + |Ω|` ([`converged`]); its
    /// covariance is `H⁻¹` at the last point.
    ///
    /// **Near the prediction** (the Gauss–Newton step from `Ω⁻` below [`NEAR_PRIOR`] of
    /// `1 + |Ω|`; on exact data it is the trapezoid's error, about 1e-6) the update is written
    /// out on plain locals instead (moving structs through it cost a sixth of the time): that
    /// step, undamped, to `Ω₁`; there `H(Ω₁)⁻¹`, the covariance; then the chord step
    /// `H(Ω⁻)⁻¹ g(Ω₁)` with the first inverse. Where it is below the bound, the result is
    /// `Ω₁`; where it is below [`NEAR`] of `1 + |Ω|` (on exact data: the second-order
    /// remainder of the first step, about 1e-11), the result is the point it reaches, checked
    /// to lower the cost and certified by one more chord step below the bound. `H(Ω⁻)⁻¹` is
    /// the inverse Hessian at the iterates to a relative `|Ω₁ − Ω⁻|/|Ω| ≤ 1e-5`, so each chord
    /// step is the Gauss–Newton step to that accuracy and the certified point is the loop's to
    /// the bound; and the result does not wait for the second inverse, only the covariance
    /// does. Anything else (a step too large, a rejected step, a singular Hessian) goes to the
    /// loop, from `Ω⁻`: so do most samples under noise (`near` carries over whether the last
    /// sample's first step was small, so that they do not compute the shortcut's first inverse
    /// for nothing).
    ///
    /// Where the result is the chord step's end, its covariance is `H⁻¹` at the step's start:
    /// `H` changes by a relative `2|step|/|Ω| ≤ 2e-8` over it (the covariance differs from the
    /// loop's by up to 3e-9 relative, measured); it is a weight of the next update, whose `Ω` it moves by
    /// that fraction of its own standard deviation. The test `update_matches_the_loop_it_replaced`
    /// compares all of it with the loop as it was, on the same inputs from exact and noisy
    /// records; `runs_match_the_loop_it_replaced` whole runs.
    #[inline(always)]
    fn update(&self, prior: Vec3, cov: Sym3, z: &Vec3, near: bool) -> (Vec3, Sym3, bool) {
        let weight = self.weight_products;
        // A floor on the prior variance keeps its inverse finite when Ω⁻ is given exactly.
        let floor = (1e-12 * (1.0 + prior.norm())).powi(2);
        let mut floored = cov;
        floored.0[0] += floor;
        floored.0[3] += floor;
        floored.0[5] += floor;
        let Some(info) = floored.inverse() else {
            return (prior, cov, near);
        };
        // The loop's setting, built only where the update goes on to the loop.
        let problem = || Correction {
            weight,
            info,
            prior,
            cov,
            z,
        };
        // At `Ω⁻` the prior's term and its gradient `info (Ω − Ω⁻)` vanish.
        let r0 = z - products(&prior);
        let wr0 = weight.mul(&r0);
        let f0 = r0.dot(&wr0);
        let hess0 = weight.sandwich_products(&prior).add(&info);
        let grad0 = products_jacobian_mul(&prior, &wr0);
        // Near the prediction: Gauss–Newton from `Ω⁻` and a chord step, both with `H(Ω⁻)⁻¹`.
        if near && let Some(inverse0) = hess0.inverse() {
            let step0 = inverse0.mul(&grad0);
            if step0.norm_squared() <= (NEAR_PRIOR * (1.0 + prior.norm())).powi(2) {
                if converged(&step0, &prior) {
                    return (prior, inverse0, true);
                }
                let w1 = prior + step0;
                let r1 = z - products(&w1);
                let wr1 = weight.mul(&r1);
                let d1 = w1 - prior;
                let id1 = info.mul(&d1);
                let f1 = r1.dot(&wr1) + d1.dot(&id1);
                if f1 <= f0
                    && let Some(posterior) = weight.sandwich_products(&w1).add(&info).inverse()
                {
                    let step1 = inverse0.mul(&(products_jacobian_mul(&w1, &wr1) - id1));
                    if converged(&step1, &w1) {
                        return (w1, posterior, true);
                    }
                    if step1.norm_squared() <= (NEAR * (1.0 + w1.norm())).powi(2) {
                        let w2 = w1 + step1;
                        let r2 = z - products(&w2);
                        let wr2 = weight.mul(&r2);
                        let d2 = w2 - prior;
                        let id2 = info.mul(&d2);
                        let f2 = r2.dot(&wr2) + d2.dot(&id2);
                        let last = inverse0.mul(&(products_jacobian_mul(&w2, &wr2) - id2));
                        if f2 <= f1 && converged(&last, &w2) {
                            return (w2, posterior, true);
                        }
                    }
                }
            }
        }
        // Farther (noise, a poor prediction): the loop from `Ω⁻`, damped from the start.
        let start = Iterate {
            w: prior,
            f: f0,
            wr: wr0,
            id: Vec3::zeros(),
            lambda: 1e-6,
            hess: hess0,
        };
        if near {
            problem().iterate_cold(start, 100)
        } else {
            problem().iterate(start, 100)
        }
    }
}

/// The size (relative to `1 + |Ω|`) below which the chord step is taken with the covariance of
/// the point it starts from (see [`ThreeTwoSolver::update`]). On the benchmark's exact record
/// the largest such step is 3.5e-9, the median 1.1e-11; a noisy sample's second step (1e-6 and
/// more) is left to the loop.
const NEAR: f64 = 1e-8;

/// The size (relative to `1 + |Ω|`) of the first Gauss–Newton step below which the update
/// iterates with the inverse Hessian at the prediction (see [`ThreeTwoSolver::update`]): the
/// chord steps then agree with Gauss–Newton's to 1e-5 relative, and damping (whose whole
/// effect is to keep larger steps from running along the ill-conditioned directions of a
/// wrong noise model) changes nothing. On exact data the step is the trapezoid's error,
/// about 1e-6; under noise it is mostly larger, and the loop's damped steps decide.
const NEAR_PRIOR: f64 = 1e-5;

/// A step of 1e-12 (relative) is rounding at the minimum: Gauss–Newton converges quadratically
/// here, so `Ω` is already exact to that, and taking or refusing the step changes nothing that
/// matters. The update stops without costing it. (Refused, raising λ from 1e-6 to 1e12 would
/// take 30 more solves for nothing.) Compared squared: the step's square root is not waited
/// for (the bound's is known earlier; for `w = Ω⁻` it is the prior floor's).
#[inline(always)]
fn converged(step: &Vec3, w: &Vec3) -> bool {
    step.norm_squared() <= (1e-12 * (1.0 + w.norm())).powi(2)
}

/// One update's cost `‖z − h(Ω)‖²_W + ‖Ω − Ω⁻‖²_info` (see [`ThreeTwoSolver::update`]).
struct Correction<'a> {
    weight: Sym3,
    info: Sym3,
    prior: Vec3,
    cov: Sym3,
    z: &'a Vec3,
}

/// A point of the iteration with what its next step needs: the cost, `W r` and
/// `info (Ω − Ω⁻)` (which the gradient reuses), the damping, the Hessian `JWJ + info`.
#[derive(Clone, Copy)]
struct Iterate {
    w: Vec3,
    f: f64,
    wr: Vec3,
    id: Vec3,
    lambda: f64,
    hess: Sym3,
}

impl Correction<'_> {
    #[inline(always)]
    fn hessian(&self, w: &Vec3) -> Sym3 {
        self.weight.sandwich_products(w).add(&self.info)
    }

    /// [`iterate`](Self::iterate) out of line: where the shortcut near the prediction was
    /// expected and did not do.
    #[cold]
    #[inline(never)]
    fn iterate_cold(&self, at: Iterate, iterations: usize) -> (Vec3, Sym3, bool) {
        self.iterate(at, iterations)
    }

    /// Up to `iterations` steps of Levenberg–Marquardt from `at`: the loop as it was before
    /// the shortcut of [`ThreeTwoSolver::update`], on plain locals; and whether its first
    /// step was below [`NEAR_PRIOR`] (for the next sample's choice).
    #[inline(always)]
    fn iterate(&self, at: Iterate, iterations: usize) -> (Vec3, Sym3, bool) {
        let Iterate {
            mut w,
            mut f,
            mut wr,
            mut id,
            mut lambda,
            mut hess,
        } = at;
        let mut near = false;
        for i in 0..iterations {
            let grad = products_jacobian_mul(&w, &wr) - id;
            let Some(step) = hess.damped(lambda).solve(&grad) else {
                break;
            };
            if i == 0 {
                near = step.norm_squared() <= (NEAR_PRIOR * (1.0 + w.norm())).powi(2);
            }
            if converged(&step, &w) {
                break;
            }
            let next = w + step;
            let r = self.z - products(&next);
            let wr_next = self.weight.mul(&r);
            let d = next - self.prior;
            let id_next = self.info.mul(&d);
            let f_next = r.dot(&wr_next) + d.dot(&id_next);
            if f_next <= f {
                w = next;
                f = f_next;
                wr = wr_next;
                id = id_next;
                lambda = (lambda / 3.0).max(1e-12);
                hess = self.hessian(&w);
            } else {
                lambda *= 4.0;
                if lambda > 1e12 {
                    break;
                }
            }
        }
        (w, hess.inverse().unwrap_or(self.cov), near)
    }
}

/// `J(Ω) v` for the Jacobian of [`products`] (symmetric, zero diagonal).
#[inline]
fn products_jacobian_mul(omega: &Vec3, v: &Vec3) -> Vec3 {
    Vec3::new(
        omega.z * v.y + omega.y * v.z,
        omega.z * v.x + omega.x * v.z,
        omega.y * v.x + omega.x * v.y,
    )
}

/// A symmetric 3×3 matrix by its upper triangle `[a00, a01, a02, a11, a12, a22]`: the
/// update's few small matrices written out (a third of the instructions of the generic
/// products and inverses, which were most of a sample's cost).
#[derive(Clone, Copy, Debug)]
struct Sym3([f64; 6]);

impl From<&Mat3> for Sym3 {
    /// The symmetric part of `m`.
    fn from(m: &Mat3) -> Self {
        let h = |i: usize, j: usize| 0.5 * (m[(i, j)] + m[(j, i)]);
        Self([m[(0, 0)], h(0, 1), h(0, 2), m[(1, 1)], h(1, 2), m[(2, 2)]])
    }
}

impl Sym3 {
    #[inline]
    fn mul(&self, v: &Vec3) -> Vec3 {
        let [a, b, c, d, e, f] = self.0;
        Vec3::new(
            a * v.x + b * v.y + c * v.z,
            b * v.x + d * v.y + e * v.z,
            c * v.x + e * v.y + f * v.z,
        )
    }

    #[inline]
    fn scaled(&self, c: f64) -> Sym3 {
        Sym3(self.0.map(|v| v * c))
    }

    #[inline]
    fn add(&self, o: &Sym3) -> Sym3 {
        Sym3(std::array::from_fn(|k| self.0[k] + o.0[k]))
    }

    /// `J W J` with `J` the Jacobian of [`products`] at `Ω` and `W` this matrix.
    #[inline]
    fn sandwich_products(&self, omega: &Vec3) -> Sym3 {
        // Columns of W J: W times the columns of J, (0, z, y), (z, 0, x), (y, x, 0), with the
        // products by the zeros left out (IEEE arithmetic may not drop them itself: `0·∞`).
        let (x, y, z) = (omega.x, omega.y, omega.z);
        let [a, b, c, d, e, f] = self.0;
        let c0 = Vec3::new(b * z + c * y, d * z + e * y, e * z + f * y);
        let c1 = Vec3::new(a * z + c * x, b * z + e * x, c * z + f * x);
        let c2 = Vec3::new(a * y + b * x, b * y + d * x, c * y + e * x);
        // (J W J)_ij = J_iᵀ (W J)_j, rows of J equal to its columns.
        Sym3([
            z * c0.y + y * c0.z,
            z * c1.y + y * c1.z,
            z * c2.y + y * c2.z,
            z * c1.x + x * c1.z,
            z * c2.x + x * c2.z,
            y * c2.x + x * c2.y,
        ])
    }

    /// `A + λ diag(A)`.
    #[inline]
    fn damped(&self, lambda: f64) -> Sym3 {
        let mut m = *self;
        m.0[0] += lambda * self.0[0];
        m.0[3] += lambda * self.0[3];
        m.0[5] += lambda * self.0[5];
        m
    }

    /// The inverse by cofactors; `None` unless the determinant is a finite number other than
    /// zero and the inverse is finite (as for the generic inverse it replaces, a singular
    /// matrix is refused, not inverted into infinities).
    #[inline]
    fn inverse(&self) -> Option<Sym3> {
        let [a, b, c, d, e, f] = self.0;
        let (c00, c01, c02) = (d * f - e * e, c * e - b * f, b * e - c * d);
        let det = a * c00 + b * c01 + c * c02;
        let inv = 1.0 / det;
        let out = [
            c00 * inv,
            c01 * inv,
            c02 * inv,
            (a * f - c * c) * inv,
            (b * c - a * e) * inv,
            (a * d - b * b) * inv,
        ];
        // One test of a sum instead of seven (`v − v` of each): a sum with an infinite or NaN
        // term is not finite, and a sum of finite terms is, unless they reach 1e307 (then it
        // overflows and the matrix is refused too; the inverses here are of `P + floor`, at most
        // 1/floor ≈ 1e24, and of `JᵀWJ + P⁻¹ (+ λ diag)`, at most the covariance's scale).
        // A zero determinant needs no test of its own: `1/0` is infinite, and so is or NaN
        // each entry it scales.
        let sum = det + out[0] + out[1] + out[2] + out[3] + out[4] + out[5];
        (zero_if_finite(sum) == 0.0).then_some(Sym3(out))
    }

    /// `A⁻¹ g` by the inverse.
    #[inline]
    fn solve(&self, g: &Vec3) -> Option<Vec3> {
        self.inverse().map(|m| m.mul(g))
    }

    #[cfg(test)]
    fn to_mat(self) -> Mat3 {
        let [a, b, c, d, e, f] = self.0;
        Mat3::new(a, b, c, b, d, e, c, e, f)
    }
}

impl Solver for ThreeTwoSolver {
    fn name(&self) -> &str {
        NAME
    }

    fn step(&mut self, t: f64, y: &[f64]) -> Result<Estimate, ReconError> {
        // Two copies of the step, each with its own update path inline: together in one
        // function, the loop's code slowed the shortcut by a sixth.
        if self.state.is_none_or(|s| s.near) {
            self.step_near(t, y)
        } else {
            self.step_far(t, y)
        }
    }
}

impl ThreeTwoSolver {
    /// The step where the last sample's first step was small (or at the first sample).
    #[inline(never)]
    fn step_near(&mut self, t: f64, y: &[f64]) -> Result<Estimate, ReconError> {
        self.advance(t, y, |s: &Self, prior, cov, z: &Vec3, _| {
            s.update(prior, cov, z, true)
        })
    }

    /// The step where it was not (noise): the loop.
    #[inline(never)]
    fn step_far(&mut self, t: f64, y: &[f64]) -> Result<Estimate, ReconError> {
        self.advance(t, y, |s: &Self, prior, cov, z: &Vec3, _| {
            s.update(prior, cov, z, false)
        })
    }

    /// [`Solver::step`] with the correction `update` (the tests drive the loop that
    /// [`update`](Self::update) replaced through it).
    #[inline(always)]
    fn advance(
        &mut self,
        t: f64,
        y: &[f64],
        update: impl Fn(&Self, Vec3, Sym3, &Vec3, bool) -> (Vec3, Sym3, bool),
    ) -> Result<Estimate, ReconError> {
        let dt = time_step(self.state.map(|s| s.t), t)?;
        let p = self.geometry.ideal_readings(y)?;
        let (accel, ang_accel, z) = self.geometry.linear_part(&p);
        let (prior, cov, before) = match (self.state, dt) {
            (Some(s), Some(dt)) => {
                let prior = s.omega + (s.ang_accel + ang_accel) * (dt / 2.0);
                // Local error of the trapezoid, dt³ Ω⃛ / 12, with Ω⃛ from the divided differences.
                let diff = (ang_accel - s.ang_accel) / dt;
                let err = match s.before {
                    Some((diff2, dt2)) => {
                        let third = (diff - diff2) * (2.0 / (dt + dt2));
                        third * (dt.powi(3) / 12.0)
                    }
                    None => (ang_accel - s.ang_accel) * (dt / 4.0),
                };
                let mut cov = s.cov.add(&self.cov_ang_accel.scaled(dt * dt / 2.0));
                cov.0[0] += err.x * err.x;
                cov.0[3] += err.y * err.y;
                cov.0[5] += err.z * err.z;
                (prior, cov, Some((diff, dt)))
            }
            _ => match self.initial_rate {
                Some(w0) => (w0, Sym3([0.0; 6]), None),
                None => {
                    let w0 = self.guess_from_products(&z);
                    let spread = w0
                        .norm_squared()
                        .max(self.cov_products.diagonal().amax().sqrt());
                    (w0, Sym3([spread, 0.0, 0.0, spread, 0.0, spread]), None)
                }
            },
        };
        let (omega, cov, near) = update(self, prior, cov, &z, self.state.is_none_or(|s| s.near));
        self.state = Some(State {
            t,
            omega,
            cov,
            ang_accel,
            before,
            near,
        });
        Ok(Estimate {
            motion: Motion::new(accel, ang_accel, omega),
            branches: 2,
            separation: 2.0 * omega.norm(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::tests::numbers;

    #[test]
    fn written_out_algebra_matches_nalgebra() {
        // Each written-out operation against the generic nalgebra expression it replaces, on
        // random symmetric positive definite matrices of condition up to ~1e4: agreement to
        // 1e-12 relative of the result's size (a few ulps times the condition number's
        // amplification in the inverse).
        let mut r = numbers(7);
        for _ in 0..2000 {
            let a = Mat3::from_fn(|_, _| r());
            let m = a * a.transpose() + Mat3::identity() * (1e-4 + r().abs());
            let s = Sym3::from(&m);
            let v = Vec3::new(r(), r(), r()) * 10.0;
            let w = Vec3::new(r(), r(), r()) * 5.0;
            let tol = |x: f64| 1e-12 * x.max(1e-300);
            assert!((s.mul(&v) - m * v).norm() <= tol((m * v).norm() + m.norm() * v.norm()));
            let j = products_jacobian(&w);
            assert!(
                (products_jacobian_mul(&w, &v) - j.transpose() * v).norm()
                    <= tol(j.norm() * v.norm())
            );
            let jwj = j.transpose() * m * j;
            assert!(
                (s.sandwich_products(&w).to_mat() - jwj).norm() <= tol(j.norm().powi(2) * m.norm())
            );
            let inv = m.try_inverse().unwrap();
            let mine = s.inverse().unwrap().to_mat();
            assert!((mine - inv).norm() <= 1e-8 * inv.norm(), "{mine} {inv}");
            assert!((mine * m - Mat3::identity()).norm() <= 1e-8);
        }
        // Singular and non-finite matrices are refused.
        assert!(Sym3([1.0, 1.0, 0.0, 1.0, 0.0, 0.0]).inverse().is_none());
        assert!(
            Sym3([f64::NAN, 0.0, 0.0, 1.0, 0.0, 1.0])
                .inverse()
                .is_none()
        );
    }

    impl ThreeTwoSolver {
        /// The update as it was before the undamped inverse served as the convergence test:
        /// damped steps throughout, the last one (below 1e-12 of `|Ω|`) only confirming the one
        /// before, then the inverse Hessian. Kept verbatim as the reference of the one in use.
        fn update_reference(&self, prior: Vec3, cov: Sym3, z: &Vec3) -> (Vec3, Sym3) {
            let weight = self.weight_products;
            let floor = (1e-12 * (1.0 + prior.norm())).powi(2);
            let mut floored = cov;
            floored.0[0] += floor;
            floored.0[3] += floor;
            floored.0[5] += floor;
            let Some(info) = floored.inverse() else {
                return (prior, cov);
            };
            let cost = |w: &Vec3| {
                let r = z - products(w);
                let wr = weight.mul(&r);
                let d = w - prior;
                let id = info.mul(&d);
                (r.dot(&wr) + d.dot(&id), wr, id)
            };
            let mut w = prior;
            let (mut f, mut wr, mut id) = cost(&w);
            let mut lambda = 1e-6;
            let mut hess = weight.sandwich_products(&w).add(&info);
            for _ in 0..100 {
                let grad = products_jacobian_mul(&w, &wr) - id;
                let Some(step) = hess.damped(lambda).solve(&grad) else {
                    break;
                };
                if step.norm() <= 1e-12 * (1.0 + w.norm()) {
                    break;
                }
                let next = w + step;
                let (f_next, wr_next, id_next) = cost(&next);
                if f_next <= f {
                    w = next;
                    f = f_next;
                    wr = wr_next;
                    id = id_next;
                    lambda = (lambda / 3.0).max(1e-12);
                    hess = weight.sandwich_products(&w).add(&info);
                } else {
                    lambda *= 4.0;
                    if lambda > 1e12 {
                        break;
                    }
                }
            }
            (w, hess.inverse().unwrap_or(cov))
        }
    }

    fn noisy_record(
        layout: &Layout,
        seed: u64,
        sigma: f64,
        samples: usize,
    ) -> (simgen::Record, Vec<Vec<f64>>) {
        let profile = simgen::MotionProfile::random_sines(seed, 3, 15.0, 30.0, 2.0);
        let opts = simgen::MotionOptions {
            samples,
            dt: 0.002,
            initial_rate: Vec3::new(1.0, -2.0, 0.5),
            integrator: simgen::Integrator::Exact,
            seed,
            ..simgen::MotionOptions::paper()
        };
        let rec = simgen::generate_motion(&profile, &opts).unwrap();
        let noise = if sigma > 0.0 {
            simgen::SensorNoise::Gaussian { sigma }
        } else {
            simgen::SensorNoise::None
        };
        let data = simgen::sensor_outputs(layout, &rec.motion, noise, seed ^ 0x5EED);
        (rec, data)
    }

    /// Relative difference of two covariances (Frobenius, against the larger).
    fn cov_difference(a: Sym3, b: Sym3) -> f64 {
        let (a, b) = (a.to_mat(), b.to_mat());
        (a - b).norm() / a.norm().max(b.norm()).max(f64::MIN_POSITIVE)
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

        /// The update in use against the loop it replaced, on the same inputs: every sample's
        /// prediction, covariance and products from a run over a noisy record (σ from 1e-4 to
        /// 0.1 m/s², or exact), with the noise given to the solver or left at its 1e-9 default
        /// (then the products contradict the prediction by up to 1e8 σ and the damped loop does
        /// the work). Both stop where the next (Gauss–Newton or chord) step is below 1e-12 of
        /// `1 + |Ω|`; they differ where one takes a step the other does not, so by a few times
        /// that bound: measured up to 1.5e-11 (of `1 + |Ω|`) over 3 000 cases, 1e-10 leaves
        /// six times that. The covariance is `H⁻¹` at the start of a chord step instead of
        /// its end: `H` changes by a relative `2|step|/|Ω|` ≤ 2e-8 there, times the condition
        /// of `H` in the inverse; measured up to 3e-9, bound 1e-5.
        #[test]
        fn update_matches_the_loop_it_replaced(
            seed in 0u64..1_000_000,
            arm in 0.03..0.3f64,
            sigma_exp in -4.0..-1.0f64,
            exact in proptest::bool::weighted(0.25),
            given in proptest::bool::ANY,
        ) {
            let layout = crate::presets::three_two_two_two(arm).unwrap();
            let sigma = if exact { 0.0 } else { 10f64.powf(sigma_exp) };
            let (rec, data) = noisy_record(&layout, seed, sigma, 300);
            let mut opts = Options::new().with_initial_rate(rec.motion[0].ang_rate);
            if given && !exact {
                opts = opts.with_noise(vec![sigma; 9]);
            }
            let mut solver = ThreeTwoSolver::new(&layout, &opts).unwrap();
            let worst = std::cell::Cell::new((0.0f64, 0.0f64));
            for (t, y) in rec.t.iter().zip(&data) {
                solver
                    .advance(*t, y, |s: &ThreeTwoSolver, prior, cov, z: &Vec3, near| {
                        let new = s.update(prior, cov, z, near);
                        let old = s.update_reference(prior, cov, z);
                        let (d_rate, d_cov) = worst.get();
                        worst.set((
                            d_rate.max((new.0 - old.0).norm() / (1.0 + old.0.norm())),
                            d_cov.max(cov_difference(new.1, old.1)),
                        ));
                        new
                    })
                    .unwrap();
            }
            let (d_rate, d_cov) = worst.get();
            proptest::prop_assert!(d_rate <= 1e-10, "Ω differs by {d_rate:e}");
            proptest::prop_assert!(d_cov <= 1e-5, "covariance differs by {d_cov:e}");
        }

        /// Whole runs of the two over a noisy record with the noise given to the solver: the
        /// differences above are carried on by the filter but not grown (it is stable); the
        /// loop itself moves by up to 3e-10 of `1 + |Ω|` over 2 000 samples when one output of
        /// every sample moves by an ulp (measured, σ = 0.1), so rounding alone is that large
        /// (measured between the two: up to 3.4e-10 over 3 000 cases), and 1e-9 bounds it.
        #[test]
        fn runs_match_the_loop_it_replaced(
            seed in 0u64..1_000_000,
            arm in 0.03..0.3f64,
            sigma_exp in -4.0..-1.0f64,
        ) {
            let layout = crate::presets::three_two_two_two(arm).unwrap();
            let sigma = 10f64.powf(sigma_exp);
            let (rec, data) = noisy_record(&layout, seed, sigma, 300);
            let opts = Options::new()
                .with_initial_rate(rec.motion[0].ang_rate)
                .with_noise(vec![sigma; 9]);
            let mut new = ThreeTwoSolver::new(&layout, &opts).unwrap();
            let mut old = new.clone();
            let mut worst = 0.0f64;
            for (t, y) in rec.t.iter().zip(&data) {
                let a = new.step(*t, y).unwrap().motion.ang_rate;
                let b = old
                    .advance(*t, y, |s: &ThreeTwoSolver, prior, cov, z: &Vec3, _| {
                        let (w, c) = s.update_reference(prior, cov, z);
                        (w, c, false)
                    })
                    .unwrap()
                    .motion
                    .ang_rate;
                worst = worst.max((a - b).norm() / (1.0 + b.norm()));
            }
            proptest::prop_assert!(worst <= 1e-9, "Ω differs by {worst:e}");
        }
    }

    #[test]
    fn written_out_linear_part_matches_the_dense_matrices() {
        let layout = crate::presets::three_two_two_two(0.07).unwrap();
        let g = ThreeTwoGeometry::identify(&layout).unwrap();
        let mut r = numbers(3);
        for _ in 0..500 {
            let p: [f64; 9] = std::array::from_fn(|_| 50.0 * r());
            let (a, b, c) = g.linear_part(&p);
            let pv = nalgebra::SVector::<f64, 9>::from_row_slice(&p);
            let scale = 1e-13 * pv.amax() / g.arm;
            assert_eq!(a, Vec3::new(p[0], p[1], p[2]));
            assert!((b - g.w_ang_accel * pv).amax() <= scale);
            assert!((c - g.w_products * pv).amax() <= scale);
        }
    }
}
