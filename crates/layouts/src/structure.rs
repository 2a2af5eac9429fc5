//! The reduced quadratic forms `Ωᵀ A_ℓ Ω = P_ℓ` of a layout (paper eq. 16) and the special
//! structure eq. 25–26 gives them for the two arrangements.

use kinematics::{Layout, Mat3};
use nalgebra::DMatrix;
use recon::ReconError;

/// Relative singular-value threshold below which a direction counts as in the null space.
pub const RANK_TOL: f64 = 1e-10;

/// The matrices `A_ℓ = Σ_j K_jℓ M_j` for an orthonormal basis `K` (N × (N − 6)) of the left null
/// space of `H = [s c]`, from the SVD of `H` padded with zero columns to N × N (so that the SVD
/// has a full `U`). Instrument scale factors are ignored (geometry only).
///
/// The basis is not unique; any property that is linear in `A` (zero diagonal, the circulant
/// family of eq. 25) holds for every basis if it holds for one.
pub fn reduced_quadratics(layout: &Layout) -> Result<Vec<Mat3>, ReconError> {
    let n = layout.len();
    if n < 6 {
        return Err(ReconError::TooFewSensors {
            solver: "reduction to quadratics".into(),
            need: 6,
            have: n,
        });
    }
    let mut h = DMatrix::zeros(n, n);
    for (j, s) in layout.sensors().iter().enumerate() {
        let (d, c) = (s.direction(), s.lever());
        for k in 0..3 {
            h[(j, k)] = d[k];
            h[(j, 3 + k)] = c[k];
        }
    }
    let svd = h.svd(true, false);
    let u = svd.u.expect("requested");
    let sv = &svd.singular_values;
    let top = sv.max();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| sv[b].total_cmp(&sv[a]));
    let rank = order.iter().filter(|&&i| sv[i] > RANK_TOL * top).count();
    if rank < 6 {
        return Err(ReconError::RankDeficient {
            matrix: "H = [s c]".into(),
            rank,
            need: 6,
            reason: "σ_L and Ω̇ are not separable from the outputs".into(),
        });
    }
    let forms: Vec<Mat3> = layout
        .sensors()
        .iter()
        .map(|s| s.quadratic_form())
        .collect();
    Ok(order[6..]
        .iter()
        .map(|&col| {
            forms
                .iter()
                .enumerate()
                .fold(Mat3::zeros(), |acc, (j, m)| acc + m * u[(j, col)])
        })
        .collect())
}

/// The parameters `(a, b, c)` of eq. 25 read off a symmetric matrix's off-diagonal
/// (`a = A_yz`, `b = A_xz`, `c = A_xy`), and the largest deviation of `A` from
/// `(a + b + c) I + [[a c b] [c b a] [b a c]]`.
pub fn circulant_fit(a: &Mat3) -> ((f64, f64, f64), f64) {
    let (pa, pb, pc) = (a[(1, 2)], a[(0, 2)], a[(0, 1)]);
    let t = pa + pb + pc;
    let model = Mat3::new(t + pa, pc, pb, pc, t + pb, pa, pb, pa, t + pc);
    ((pa, pb, pc), (a - model).amax())
}

/// The eigenvalues of eq. 26 for the family of eq. 25:
/// `2(a+b+c)` and `a + b + c ± √(a² + b² + c² − ab − ac − bc)`.
pub fn circulant_eigenvalues(a: f64, b: f64, c: f64) -> [f64; 3] {
    let t = a + b + c;
    let r = (a * a + b * b + c * c - a * b - a * c - b * c)
        .max(0.0)
        .sqrt();
    [2.0 * t, t + r, t - r]
}
