//! The derivation against independent routes: the predicted output against `kinematics`' field
//! model, the error-equation row against central differences through the exact update, and the
//! exact orthogonal `U`.

use calib::frame::exact_rotation;
use calib::{Frame, error_equation};
use kinematics::{Mat3, Sensor, Vec3, skew};
use proptest::prelude::*;

use crate::common::true_sensor;

#[test]
fn frame_reproduces_the_geometry_and_is_orthogonal() {
    let f = Frame::new(&Vec3::new(0.3, 0.1, -0.2), &Vec3::new(0.0, 2.0, 0.5)).unwrap();
    assert!((f.position() - Vec3::new(0.3, 0.1, -0.2)).norm() < 1e-15);
    assert!((f.direction() - Vec3::new(0.0, 2.0, 0.5).normalize()).norm() < 1e-15);
    assert!((f.q.transpose() * f.q - Mat3::identity()).norm() < 1e-15);
    assert!((f.q.determinant() - 1.0).abs() < 1e-15);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn exact_rotation_is_orthogonal_and_first_order_i_minus_skew(
        e in testkit::vec3(0.57),
    ) {
        prop_assume!(e.norm() <= 0.99);
        let u = exact_rotation(&e).unwrap();
        // Orthogonality to rounding (entries are O(1)).
        prop_assert!((u.transpose() * u - Mat3::identity()).norm() < 1e-14);
        prop_assert!((u.determinant() - 1.0).abs() < 1e-14);
        // U(hε) = I − h{ε} + O(h²).
        let h = 1e-6;
        let uh = exact_rotation(&(e * h)).unwrap();
        prop_assert!((uh - (Mat3::identity() - skew(&e) * h)).norm() < 1e-11);
    }

    #[test]
    fn predicted_output_equals_the_field_model(
        s in true_sensor(),
        m in testkit::motion(5.0, 5.0, 5.0),
    ) {
        let f = Frame::new(&s.position(), &s.direction()).unwrap();
        let (p, _) = error_equation(&f, &m);
        let direct = kinematics::ideal_output(&m, &s.position(), &s.direction());
        // Terms up to |R|·|Ω|² ≈ 1·75 m/s²: agreement to rounding of that scale.
        prop_assert!((p - direct).abs() < 1e-13 * (1.0 + direct.abs() + 75.0));
    }

    #[test]
    fn error_equation_matches_central_differences_of_the_exact_update(
        s in true_sensor(),
        m in testkit::motion(5.0, 5.0, 5.0),
    ) {
        let f = Frame::new(&s.position(), &s.direction()).unwrap();
        let (_, g) = error_equation(&f, &m);
        let out = |step: [f64; 5]| {
            let g2 = f.updated(step[0], step[1], &Vec3::new(step[2], step[3], step[4])).unwrap();
            let sensor = Sensor::new("x", g2.position(), g2.direction()).unwrap();
            sensor.ideal(&m)
        };
        for k in 0..5 {
            // Central differences with h = 1e-5: truncation h²·p''' ≈ 1e-10·100, rounding
            // ε·|p|/h ≈ 1e-9; the tolerance covers both with a margin.
            let h = 1e-5;
            let mut sp = [0.0; 5];
            let mut sm = [0.0; 5];
            sp[k] = h;
            sm[k] = -h;
            let fd = (out(sp) - out(sm)) / (2.0 * h);
            let scale = 1.0 + g[k].abs() + 100.0 * s.position().norm();
            prop_assert!((fd - g[k]).abs() < 1e-7 * scale, "k = {}: {} vs {}", k, g[k], fd);
        }
    }
}
