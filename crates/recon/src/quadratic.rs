//! Small numerical kernels for systems of homogeneous quadratics `Ωᵀ A_ℓ Ω = P_ℓ`:
//! Gauss–Newton polishing on all equations (QR by Givens rotations, no allocation), the real
//! roots of a cubic, and every real intersection of three quadratics through a pencil of conics.

use kinematics::{Mat3, Vec3};
use nalgebra::SymmetricEigen;

/// Result of [`polish`]: the point reached and how well it satisfies the equations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Polished {
    /// The polished `Ω`.
    pub omega: Vec3,
    /// `‖(Ωᵀ A_ℓ Ω − P_ℓ)_ℓ‖₂`.
    pub residual: f64,
    /// The size of the terms of the equations at `Ω`, `‖P‖ + |Ω|² (Σ ‖A_ℓ‖²)^½`: residuals are
    /// judged relative to it.
    pub scale: f64,
}

/// The residual norm and scale of the equations at `omega`.
pub fn residual(a: &[Mat3], p: &[f64], omega: &Vec3) -> (f64, f64) {
    let mut r2 = 0.0;
    let mut p2 = 0.0;
    let mut a2 = 0.0;
    for (al, pl) in a.iter().zip(p) {
        let f = omega.dot(&(al * omega)) - pl;
        r2 += f * f;
        p2 += pl * pl;
        a2 += al.norm_squared();
    }
    (r2.sqrt(), p2.sqrt() + omega.norm_squared() * a2.sqrt())
}

/// Adds one row `row·δ ≈ rhs` to the triangular least-squares factor `(r, z)` by Givens
/// rotations.
fn givens_row(r: &mut Mat3, z: &mut Vec3, mut row: [f64; 3], mut rhs: f64) {
    for i in 0..3 {
        if row[i] == 0.0 {
            continue;
        }
        let h = r[(i, i)].hypot(row[i]);
        let (c, s) = (r[(i, i)] / h, row[i] / h);
        for k in i..3 {
            let (a, b) = (r[(i, k)], row[k]);
            r[(i, k)] = c * a + s * b;
            row[k] = -s * a + c * b;
        }
        let (a, b) = (z[i], rhs);
        z[i] = c * a + s * b;
        rhs = -s * a + c * b;
    }
}

/// Gauss–Newton on all equations `Ωᵀ A_ℓ Ω = P_ℓ` from `start`: each step solves
/// `min ‖J δ + F‖` (rows `2(A_ℓ Ω)ᵀ`) by a QR factorisation, with a tiny Levenberg damping
/// (1e-10 of ‖J‖) so a step stays bounded at a double root, and step halving when the residual
/// would grow. Stops when the step is below 1e-15 of `|Ω|` or after `max_iter` steps.
pub fn polish(a: &[Mat3], p: &[f64], start: Vec3, max_iter: usize) -> Polished {
    let mut w = start;
    let (mut res, _) = residual(a, p, &w);
    for _ in 0..max_iter {
        let mut r = Mat3::zeros();
        let mut z = Vec3::zeros();
        let mut jn2 = 0.0;
        for (al, pl) in a.iter().zip(p) {
            let g = al * w * 2.0;
            let f = w.dot(&(al * w)) - pl;
            jn2 += g.norm_squared();
            givens_row(&mut r, &mut z, [g.x, g.y, g.z], -f);
        }
        let damp = 1e-10 * jn2.sqrt().max(f64::MIN_POSITIVE);
        for i in 0..3 {
            let mut row = [0.0; 3];
            row[i] = damp;
            givens_row(&mut r, &mut z, row, 0.0);
        }
        // Back substitution R δ = z.
        let mut d = Vec3::zeros();
        for i in (0..3).rev() {
            let mut s = z[i];
            for k in i + 1..3 {
                s -= r[(i, k)] * d[k];
            }
            d[i] = if r[(i, i)] != 0.0 { s / r[(i, i)] } else { 0.0 };
        }
        if !d.iter().all(|v| v.is_finite()) {
            break;
        }
        let mut step = 1.0;
        let mut accepted = false;
        for _ in 0..12 {
            let trial = w + d * step;
            let (rt, _) = residual(a, p, &trial);
            if rt <= res {
                w = trial;
                res = rt;
                accepted = true;
                break;
            }
            step *= 0.5;
        }
        if !accepted || (d * step).norm() <= 1e-15 * w.norm().max(f64::MIN_POSITIVE) || res == 0.0 {
            break;
        }
    }
    let (residual, scale) = residual(a, p, &w);
    Polished {
        omega: w,
        residual,
        scale,
    }
}

/// Real roots of `c[3] x³ + c[2] x² + c[1] x + c[0]` (`c[3] ≠ 0`), each refined by Newton.
pub fn cubic_roots(c: [f64; 4]) -> Vec<f64> {
    let (a, b, cc) = (c[2] / c[3], c[1] / c[3], c[0] / c[3]);
    // Depressed cubic t³ + pt + q with x = t − a/3.
    let p = b - a * a / 3.0;
    let q = 2.0 * a * a * a / 27.0 - a * b / 3.0 + cc;
    let disc = (q / 2.0).powi(2) + (p / 3.0).powi(3);
    let mut roots = Vec::with_capacity(3);
    if disc > 0.0 {
        let sq = disc.sqrt();
        let u = (-q / 2.0 + sq).cbrt();
        let v = (-q / 2.0 - sq).cbrt();
        roots.push(u + v - a / 3.0);
    } else if p == 0.0 {
        roots.push(-a / 3.0);
    } else {
        let m = 2.0 * (-p / 3.0).sqrt();
        let arg = (3.0 * q / (p * m)).clamp(-1.0, 1.0);
        let theta = arg.acos() / 3.0;
        for k in 0..3 {
            roots.push(m * (theta - 2.0 * std::f64::consts::PI * k as f64 / 3.0).cos() - a / 3.0);
        }
    }
    for x in &mut roots {
        for _ in 0..3 {
            let f = ((c[3] * *x + c[2]) * *x + c[1]) * *x + c[0];
            let df = (3.0 * c[3] * *x + 2.0 * c[2]) * *x + c[1];
            if df == 0.0 {
                break;
            }
            let nx = *x - f / df;
            if !nx.is_finite() {
                break;
            }
            *x = nx;
        }
    }
    roots
}

fn adjugate(m: &Mat3) -> Mat3 {
    let c = |r1: usize, c1: usize, r2: usize, c2: usize| {
        m[(r1, c1)] * m[(r2, c2)] - m[(r1, c2)] * m[(r2, c1)]
    };
    // adj(M) = cofactor matrixᵀ.
    Mat3::new(
        c(1, 1, 2, 2),
        -c(0, 1, 2, 2),
        c(0, 1, 1, 2),
        -c(1, 0, 2, 2),
        c(0, 0, 2, 2),
        -c(0, 0, 1, 2),
        c(1, 0, 2, 1),
        -c(0, 0, 2, 1),
        c(0, 0, 1, 1),
    )
}

/// Two orthonormal vectors spanning the plane normal to `n` (non-zero).
fn plane_basis(n: &Vec3) -> (Vec3, Vec3) {
    let n = n.normalize();
    let helper = if n.x.abs() < 0.6 {
        Vec3::x()
    } else if n.y.abs() < 0.6 {
        Vec3::y()
    } else {
        Vec3::z()
    };
    let e1 = n.cross(&helper).normalize();
    (e1, n.cross(&e1))
}

/// The real directions `x` (2-vectors, unit) with `xᵀ S x = 0` for a symmetric 2×2 `S`
/// given as `(s11, s12, s22)`: none when `S` is definite, one or two otherwise.
fn null_directions_2(s11: f64, s12: f64, s22: f64) -> Vec<[f64; 2]> {
    let tr = s11 + s22;
    let dif = s11 - s22;
    let rad = (dif * dif / 4.0 + s12 * s12).sqrt();
    let (n1, n2) = (tr / 2.0 + rad, tr / 2.0 - rad);
    let scale = n1.abs().max(n2.abs());
    if scale == 0.0 {
        return Vec::new(); // The whole plane: a degenerate case without isolated points.
    }
    // Same sign and both clearly away from zero: no real direction.
    if n1 * n2 > 0.0 {
        return Vec::new();
    }
    // Eigenvector of n1.
    let w1 = if rad == 0.0 {
        [1.0, 0.0]
    } else if dif >= 0.0 {
        let v = [dif / 2.0 + rad, s12];
        let l = v[0].hypot(v[1]);
        [v[0] / l, v[1] / l]
    } else {
        let v = [s12, -dif / 2.0 + rad];
        let l = v[0].hypot(v[1]);
        [v[0] / l, v[1] / l]
    };
    let w2 = [-w1[1], w1[0]];
    let (a, b) = (n1.max(0.0).sqrt(), (-n2).max(0.0).sqrt());
    // x ⟂ a w1 ± b w2.
    let mut out = Vec::with_capacity(2);
    for sgn in [1.0, -1.0] {
        let l = [a * w1[0] + sgn * b * w2[0], a * w1[1] + sgn * b * w2[1]];
        let len = l[0].hypot(l[1]);
        if len > 0.0 {
            out.push([-l[1] / len, l[0] / len]);
        }
        if b == 0.0 || a == 0.0 {
            break; // A double direction.
        }
    }
    out
}

/// Every real `Ω` (both signs) with `Ωᵀ B_i Ω = Q_i`, i = 1, 2, 3, before polishing.
///
/// With `Ω = ρ u`, `|u| = 1`: every combination `c` with `c·Q = 0` gives a conic
/// `uᵀ(Σ c_i B_i)u = 0`; two orthonormal such `c` give the conics `C₁`, `C₂`. A real root of the
/// cubic `det(cos θ C₁ + sin θ C₂) = 0` gives a degenerate member, which splits into two lines
/// (planes through the origin); each meets the orthogonal member `−sin θ C₁ + cos θ C₂` in at
/// most two directions `u`, and `ρ² = Q·a / |a|²` with `a_i = uᵀ B_i u` must be positive.
/// When `Q = 0` the only isolated solution is `Ω = 0`.
pub fn intersect_three(b: &[Mat3; 3], q: &[f64; 3]) -> Vec<Vec3> {
    let qv = Vec3::new(q[0], q[1], q[2]);
    let qn = qv.norm();
    if qn == 0.0 || !qn.is_finite() {
        return vec![Vec3::zeros()];
    }
    let (c1, c2) = plane_basis(&qv);
    let comb = |c: &Vec3| b[0] * c.x + b[1] * c.y + b[2] * c.z;
    let k1 = comb(&c1);
    let k2 = comb(&c2);
    // det(k1 + λ k2) = det k1 + λ tr(adj(k1) k2) + λ² tr(k1 adj(k2)) + λ³ det k2.
    let d = [
        k1.determinant(),
        (adjugate(&k1) * k2).trace(),
        (k1 * adjugate(&k2)).trace(),
        k2.determinant(),
    ];
    // Angles θ of the degenerate members cos θ k1 + sin θ k2.
    let mut thetas = Vec::with_capacity(3);
    if d[3].abs() >= d[0].abs() && d[3] != 0.0 {
        for l in cubic_roots(d) {
            thetas.push(l.atan());
        }
    } else if d[0] != 0.0 {
        // In μ = cos θ / sin θ: d0 μ³ + d1 μ² + d2 μ + d3.
        for mu in cubic_roots([d[3], d[2], d[1], d[0]]) {
            thetas.push((1.0f64).atan2(mu));
        }
    } else {
        // Both k1 and k2 singular: k1 itself is degenerate.
        thetas.push(0.0);
    }
    // Pick the degenerate member that is most clearly a pair of real lines.
    let mut best: Option<(f64, Mat3, Mat3)> = None;
    for th in thetas {
        let (s, c) = th.sin_cos();
        let dm = k1 * c + k2 * s;
        let em = k2 * c - k1 * s;
        let eig = SymmetricEigen::new(dm);
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&i, &j| {
            eig.eigenvalues[i]
                .abs()
                .total_cmp(&eig.eigenvalues[j].abs())
        });
        let (ma, mb) = (eig.eigenvalues[idx[2]], eig.eigenvalues[idx[1]]);
        let score = -ma * mb / (ma * ma + mb * mb).max(f64::MIN_POSITIVE);
        if best.as_ref().is_none_or(|(bs, _, _)| score > *bs) {
            let va: Vec3 = eig.eigenvectors.column(idx[2]).into();
            let vb: Vec3 = eig.eigenvectors.column(idx[1]).into();
            // Lines: √|ma| (va·u) = ±√|mb| (vb·u), written as the two normals.
            let (sa, sb) = (ma.abs().sqrt(), mb.abs().sqrt());
            let lines = Mat3::from_columns(&[va * sa + vb * sb, va * sa - vb * sb, Vec3::zeros()]);
            best = Some((score, lines, em));
        }
    }
    let mut out = Vec::with_capacity(8);
    let Some((score, lines, em)) = best else {
        return out;
    };
    // Opposite signs (score > 0) or a rank-one member (score ≈ 0, a double line).
    if score < -1e-12 {
        return out;
    }
    for li in 0..2 {
        let normal: Vec3 = lines.column(li).into();
        if normal.norm() == 0.0 {
            continue;
        }
        let (e1, e2) = plane_basis(&normal);
        let s11 = e1.dot(&(em * e1));
        let s12 = e1.dot(&(em * e2));
        let s22 = e2.dot(&(em * e2));
        for x in null_directions_2(s11, s12, s22) {
            let u = (e1 * x[0] + e2 * x[1]).normalize();
            let av = Vec3::new(u.dot(&(b[0] * u)), u.dot(&(b[1] * u)), u.dot(&(b[2] * u)));
            let an = av.norm_squared();
            if an == 0.0 {
                continue;
            }
            let rho2 = qv.dot(&av) / an;
            if rho2 > 0.0 {
                let w = u * rho2.sqrt();
                out.push(w);
                out.push(-w);
            }
        }
        if score.abs() <= 1e-12 {
            break; // A double line: both normals coincide.
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_roots_of_known_polynomials() {
        // (x − 1)(x − 2)(x + 3) = x³ − 7x + 6.
        let mut r = cubic_roots([6.0, -7.0, 0.0, 1.0]);
        r.sort_by(f64::total_cmp);
        assert_eq!(r.len(), 3);
        for (x, e) in r.iter().zip([-3.0, 1.0, 2.0]) {
            assert!((x - e).abs() < 1e-12, "{x} vs {e}");
        }
        // x³ + x + 1: one real root −0.6823278038280193.
        let r = cubic_roots([1.0, 1.0, 0.0, 1.0]);
        assert_eq!(r.len(), 1);
        assert!((r[0] + 0.682_327_803_828_019_3).abs() < 1e-14);
    }

    #[test]
    fn adjugate_is_det_times_inverse() {
        let m = Mat3::new(2.0, 1.0, 0.5, -1.0, 3.0, 0.2, 0.4, 0.0, 1.5);
        let want = m.try_inverse().unwrap() * m.determinant();
        assert!((adjugate(&m) - want).norm() < 1e-13);
    }

    #[test]
    fn null_directions_of_indefinite_form() {
        // x² − y² = 0: the diagonals.
        let d = null_directions_2(1.0, 0.0, -1.0);
        assert_eq!(d.len(), 2);
        for x in d {
            assert!((x[0].abs() - x[1].abs()).abs() < 1e-15);
        }
        assert!(null_directions_2(1.0, 0.0, 2.0).is_empty());
    }
}
