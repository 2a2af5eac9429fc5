//! The paper's parameterisation of one sensor's geometry (eq. 3–4, 8): range `R`, angle `φ`
//! between `r = R/|R|` and `s`, and the orthogonal frame `Q = [s t s×t]`.

use kinematics::{Mat3, Vec3, skew};

use crate::CalibError;

/// Below this range (m) the seismic point is taken to be at the origin: no sensor is mounted a
/// nanometre from the body origin, and `r = R/|R|` would be dominated by rounding.
pub(crate) const MIN_RANGE: f64 = 1e-9;
/// Below this angle (rad) between `R` and `±s` the axis `t = s×r/sin φ` is treated as undefined:
/// at 1e-6 rad about ten of its sixteen digits are already lost to rounding in `s×r`.
pub(crate) const MIN_ANGLE: f64 = 1e-6;

/// One sensor's geometry in the paper's variables: `R_vec = R·Q·[cos φ, 0, −sin φ]ᵀ` and
/// `s = Q·e₁` (eq. 3 written in the frame `Q`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Range `R` (m): the distance of the seismic point from the body origin.
    pub range: f64,
    /// Angle `φ` between `r` and `s`, rad.
    pub angle: f64,
    /// Orthogonal matrix `Q = [s t s×t]`, columns in body coordinates.
    pub q: Mat3,
}

impl Frame {
    /// The frame of a position and a unit direction (eq. 3–4).
    ///
    /// Refuses `R = 0` ([`CalibError::ZeroPosition`]) and `R ∥ s`
    /// ([`CalibError::ParallelGeometry`]): there `t` does not exist.
    pub fn new(position: &Vec3, direction: &Vec3) -> Result<Self, CalibError> {
        let range = position.norm();
        if range.is_nan() || range <= MIN_RANGE {
            return Err(CalibError::ZeroPosition { range });
        }
        let r = position / range;
        let s = direction.normalize();
        let c = s.cross(&r);
        let (sin, cos) = (c.norm(), s.dot(&r));
        let angle = sin.atan2(cos);
        if angle.min(std::f64::consts::PI - angle) < MIN_ANGLE {
            return Err(CalibError::ParallelGeometry {
                angle: angle.min(std::f64::consts::PI - angle),
            });
        }
        let t = c / sin;
        let w = s.cross(&t);
        Ok(Self {
            range,
            angle,
            q: Mat3::from_columns(&[s, t, w]),
        })
    }

    /// The position `R_vec` in body coordinates, m.
    pub fn position(&self) -> Vec3 {
        self.q * self.local_r() * self.range
    }

    /// The unit sensitive direction `s = Q e₁`.
    pub fn direction(&self) -> Vec3 {
        self.q.column(0).into_owned()
    }

    /// `r` in the frame's own coordinates: `[cos φ, 0, −sin φ]` (eq. 3).
    pub fn local_r(&self) -> Vec3 {
        let (sin, cos) = self.angle.sin_cos();
        Vec3::new(cos, 0.0, -sin)
    }

    /// The frame after the update `R ← R + δ`, `φ ← φ + θ`, `Q ← Q·U(ε)` (the paper's recipe);
    /// `None` when `|ε| > 1`, where `U(ε)` is not defined.
    pub fn updated(&self, delta: f64, theta: f64, eps: &Vec3) -> Option<Self> {
        let u = exact_rotation(eps)?;
        Some(Self {
            range: self.range + delta,
            angle: self.angle + theta,
            q: self.q * u,
        })
    }
}

/// The exactly orthogonal `U = I − {ε} + {ε}²/(1 + cos A)` with `sin A = |ε|` (the paper, below
/// eq. 8): the rotation by the angle `A` about `−ε/|ε|`, equal to `I − {ε}` to first order.
/// `None` when `|ε| > 1`.
pub fn exact_rotation(eps: &Vec3) -> Option<Mat3> {
    let n2 = eps.norm_squared();
    if n2.is_nan() || n2 > 1.0 {
        return None;
    }
    let cos_a = (1.0 - n2).sqrt();
    let k = skew(eps);
    Some(Mat3::identity() - k + k * k / (1.0 + cos_a))
}

/// `∂R_vec/∂(δ, θ, ε₁, ε₂, ε₃)` and `∂s/∂(δ, θ, ε₁, ε₂, ε₃)` at `ε = 0`, as 3×5 column lists:
/// `U ≈ I − {ε}` gives `∂(U v)/∂ε = {v}`.
pub(crate) fn geometry_jacobian(f: &Frame) -> ([Vec3; 5], [Vec3; 5]) {
    let (sin, cos) = f.angle.sin_cos();
    let rl = f.local_r();
    let kr = f.q * skew(&rl) * f.range;
    let ks = f.q * skew(&Vec3::x());
    let dpos = [
        f.q * rl,
        f.q * Vec3::new(-sin, 0.0, -cos) * f.range,
        kr.column(0).into_owned(),
        kr.column(1).into_owned(),
        kr.column(2).into_owned(),
    ];
    let ddir = [
        Vec3::zeros(),
        Vec3::zeros(),
        ks.column(0).into_owned(),
        ks.column(1).into_owned(),
        ks.column(2).into_owned(),
    ];
    (dpos, ddir)
}
