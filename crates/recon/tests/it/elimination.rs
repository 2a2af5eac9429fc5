//! The elimination: `HᵀK = 0`, `KᵀK = I`, `Ωᵀ A_ℓ Ω = K_ℓᵀ q(Ω)`, back-substitution, refusals.

use kinematics::{Layout, Motion, Sensor, Vec3};
use proptest::prelude::*;
use recon::{Elimination, ReconError};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn identities_hold(layout in testkit::layout(10, 0.3), m in testkit::motion(20.0, 50.0, 10.0)) {
        let e = Elimination::new(&layout).unwrap();
        let (h, k) = (e.h(), e.k());
        // Orthonormality and the null space to rounding: entries are O(1), so 1e-12 is
        // ~5000 ulps, the slack of an SVD of a 10×6 matrix.
        prop_assert!((h.transpose() * k).abs().max() < 1e-12);
        prop_assert!((k.transpose() * k - nalgebra::DMatrix::identity(4, 4)).abs().max() < 1e-12);
        let p = layout.outputs(&m);
        let big_p = e.projected(&p);
        for (l, a) in e.a().iter().enumerate() {
            let lhs = m.ang_rate.dot(&(a * m.ang_rate));
            // Terms of size |Ω|²·|M| ≤ 100·0.6: relative 1e-12 of that scale.
            prop_assert!((lhs - big_p[l]).abs() < 1e-12 * (1.0 + m.ang_rate.norm_squared()));
        }
        let (accel, ang_accel) = e.back_substitute(&p, &m.ang_rate);
        // cond(H) ≲ 1e3 on these layouts: 1e-10 of the motion's scale is generous and tight.
        let scale = 1.0 + m.accel.norm() + m.ang_accel.norm() + m.ang_rate.norm_squared();
        prop_assert!((accel - m.accel).norm() < 1e-10 * scale);
        prop_assert!((ang_accel - m.ang_accel).norm() < 1e-10 * scale);
    }
}

#[test]
fn bias_and_scale_are_removed() {
    let base = simgen::random_layout(9, 0.3, 4);
    let sensors: Vec<Sensor> = base
        .sensors()
        .iter()
        .enumerate()
        .map(|(i, s)| {
            s.with_instrument(0.1 * i as f64, 1.0 + 0.01 * i as f64)
                .unwrap()
        })
        .collect();
    let layout = Layout::new(sensors).unwrap();
    let e = Elimination::new(&layout).unwrap();
    let m = Motion::new(
        Vec3::new(1.0, 2.0, 3.0),
        Vec3::new(-1.0, 0.5, 2.0),
        Vec3::new(3.0, 1.0, -2.0),
    );
    let mut p = vec![0.0; 9];
    e.ideal_outputs(&layout.outputs(&m), &mut p).unwrap();
    for (pj, s) in p.iter().zip(base.sensors()) {
        assert!((pj - s.ideal(&m)).abs() < 1e-13);
    }
    let mut bad = layout.outputs(&m);
    bad[3] = f64::NAN;
    assert!(matches!(
        e.ideal_outputs(&bad, &mut p),
        Err(ReconError::NonFinite { .. })
    ));
    assert!(matches!(
        e.ideal_outputs(&bad[..8], &mut p),
        Err(ReconError::WrongLength {
            expected: 9,
            got: 8
        })
    ));
}

#[test]
fn degenerate_layouts_are_refused_with_the_reason() {
    // Every sensor at the origin: no lever arm, H has rank 3.
    let at_origin = Layout::new(
        (0..9)
            .map(|i| {
                let d = Vec3::new(1.0, 0.1 * i as f64, 0.02 * (i * i) as f64);
                Sensor::new(format!("a{i}"), Vec3::zeros(), d).unwrap()
            })
            .collect(),
    )
    .unwrap();
    match Elimination::new(&at_origin) {
        Err(ReconError::RankDeficient { rank, need, .. }) => assert_eq!((rank, need), (3, 6)),
        other => panic!("expected rank deficiency, got {other:?}"),
    }
    // A layout shrunk to a micrometre: lever arms 1e-6 of the directions.
    let tiny = simgen::random_layout(9, 1e-9, 3);
    assert!(matches!(
        Elimination::new(&tiny),
        Err(ReconError::IllConditioned { .. })
    ));
    let six = simgen::random_layout(6, 0.3, 3);
    assert!(matches!(
        Elimination::new(&six),
        Err(ReconError::TooFewSensors { .. })
    ));
    let msg = Elimination::new(&at_origin).unwrap_err().to_string();
    assert!(msg.contains("rank 3 < 6"), "{msg}");
}
