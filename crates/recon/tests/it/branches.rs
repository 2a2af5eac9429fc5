//! `Pencil::branches` against an independent multistart Newton on samples with 2, 4 and 8 real
//! solutions.

use kinematics::{Mat3, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use recon::{Branch, Elimination, Pencil};

/// Plain Newton on the three equations with an LU solve (independent of the crate's QR
/// polish); `None` unless it converges to a residual of 1e-11 of the scale.
fn newton(a: &[Mat3], p: &[f64], mut w: Vec3) -> Option<Vec3> {
    for _ in 0..60 {
        let f = Vec3::new(
            w.dot(&(a[0] * w)) - p[0],
            w.dot(&(a[1] * w)) - p[1],
            w.dot(&(a[2] * w)) - p[2],
        );
        let j = Mat3::from_rows(&[
            (a[0] * w * 2.0).transpose(),
            (a[1] * w * 2.0).transpose(),
            (a[2] * w * 2.0).transpose(),
        ]);
        let d = j.lu().solve(&(-f))?;
        w += d;
        if !w.iter().all(|v| v.is_finite()) || w.norm() > 1e4 {
            return None;
        }
        if d.norm() < 1e-14 * w.norm() {
            break;
        }
    }
    let scale = p.iter().map(|x| x.abs()).sum::<f64>() + w.norm_squared();
    let r = (0..3)
        .map(|l| (w.dot(&(a[l] * w)) - p[l]).abs())
        .sum::<f64>();
    (r < 1e-11 * scale).then_some(w)
}

fn multistart(a: &[Mat3], p: &[f64], rng: &mut ChaCha8Rng) -> Vec<Vec3> {
    let mut roots: Vec<Vec3> = Vec::new();
    for _ in 0..1500 {
        let u = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize();
        // Scale the direction onto the equations in the least-squares sense when possible,
        // else start at a random magnitude.
        let av: Vec<f64> = a.iter().map(|al| u.dot(&(al * u))).collect();
        let num: f64 = av.iter().zip(p).map(|(x, y)| x * y).sum();
        let den: f64 = av.iter().map(|x| x * x).sum();
        let rho = if num > 0.0 {
            (num / den).sqrt()
        } else {
            rng.random_range(0.1..30.0)
        };
        if let Some(w) = newton(a, p, u * rho * rng.random_range(0.7..1.3))
            && !roots
                .iter()
                .any(|r| (r - w).norm() < 1e-6 * w.norm().max(1e-3))
        {
            roots.push(w);
        }
    }
    roots
}

#[test]
fn pencil_finds_the_same_solutions_as_multistart_newton() {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let mut found = std::collections::BTreeMap::new();
    let mut tries = 0;
    while found.len() < 3 && tries < 400 {
        tries += 1;
        let layout = simgen::random_layout(9, 0.3, 1000 + tries);
        let e = Elimination::new(&layout).unwrap();
        let pencil = Pencil::new(&e).unwrap();
        let w = Vec3::new(
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
        );
        let big_p: Vec<f64> = e.a().iter().map(|a| w.dot(&(a * w))).collect();
        let mut got: Vec<Branch> = Vec::new();
        pencil.branches(e.a(), &big_p, &[], 1.0, 0.0, &mut got);
        let count = got.len();
        if ![2, 4, 8].contains(&count) || found.contains_key(&count) {
            continue;
        }
        let reference = multistart(e.a(), &big_p, &mut rng);
        assert_eq!(
            reference.len(),
            count,
            "try {tries}: pencil {:?} vs multistart {:?}",
            got.iter().map(|b| b.omega).collect::<Vec<_>>(),
            reference
        );
        for r in &reference {
            // Both are polished roots: agreement to 1e-8 of |Ω| (well-separated roots).
            assert!(
                got.iter().any(|b| (b.omega - r).norm() < 1e-8 * r.norm()),
                "multistart root {r} missing from the pencil's set"
            );
        }
        assert!(
            got.iter().any(|b| (b.omega - w).norm() < 1e-8 * w.norm()),
            "truth missing"
        );
        found.insert(count, tries);
    }
    assert_eq!(
        found.len(),
        3,
        "samples with 2, 4 and 8 solutions found: {found:?}"
    );
}

#[test]
fn zero_rate_is_a_branch() {
    let layout = simgen::random_layout(9, 0.3, 5);
    let e = Elimination::new(&layout).unwrap();
    let pencil = Pencil::new(&e).unwrap();
    let mut got = Vec::new();
    pencil.branches(e.a(), &[0.0; 3], &[], 1.0, 0.0, &mut got);
    assert!(got.iter().any(|b| b.omega == Vec3::zeros()), "{got:?}");
}
