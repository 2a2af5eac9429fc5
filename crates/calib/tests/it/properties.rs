//! Property tests over random geometries, perturbations and rich motions.

use calib::{CalibOptions, Method, calibrate, calibrate_layout};
use kinematics::{Layout, SensorModel};
use proptest::prelude::*;
use simgen::{SensorNoise, sensor_outputs};

use crate::common::{
    apply, fd_gauss_newton, perturbed, relative_gradient, rich_motion, rss, true_sensor,
};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn exact_data_converge_to_the_truth(
        truth in true_sensor(),
        pert in perturbed(0.02, 5f64.to_radians()),
        seed in 0u64..1000,
        lm in any::<bool>(),
    ) {
        let nominal = apply(&truth, &pert);
        let m = rich_motion(seed, 200);
        let y: Vec<f64> = m.iter().map(|x| truth.output(x)).collect();
        let opts = CalibOptions {
            method: if lm { Method::LevenbergMarquardt } else { Method::GaussNewton },
            ..CalibOptions::default()
        };
        let c = calibrate(&nominal, &m, &y, &opts).unwrap();
        prop_assert!(c.converged, "{} iterations", c.iterations);
        let r = truth.position().norm();
        // Exact data: the truth is the unique zero-residual point; the estimate matches it to
        // rounding amplified by the condition number (≤ 1e4 here), relative to |R|.
        prop_assert!((c.sensor.position() - truth.position()).norm() < 1e-9 * r,
            "position error {:e} for |R| = {r}", (c.sensor.position() - truth.position()).norm());
        prop_assert!((c.sensor.direction() - truth.direction()).norm() < 1e-9);
    }

    #[test]
    fn noisy_data_give_a_stationary_point_of_the_plain_problem(
        truth in true_sensor(),
        pert in perturbed(0.02, 5f64.to_radians()),
        seed in 0u64..1000,
    ) {
        let nominal = apply(&truth, &pert);
        let m = rich_motion(seed, 150);
        let layout = Layout::new(vec![truth.clone()]).unwrap();
        let y: Vec<f64> = sensor_outputs(&layout, &m, SensorNoise::Gaussian { sigma: 0.02 }, seed)
            .into_iter()
            .map(|r| r[0])
            .collect();
        let c = calibrate(&nominal, &m, &y, &CalibOptions::default()).unwrap();
        prop_assert!(c.converged);
        let u = c.uncertainty.clone().unwrap();
        // The independent route: finite-difference Gauss–Newton over (R, s) from the same start.
        let (p_fd, d_fd) = fd_gauss_newton(nominal.position(), nominal.direction(), &m, &y);
        // Both find the same stationary point; the difference is set by the finite-difference
        // Jacobian's error (≈1e-10 relative), far below the 1-σ uncertainty.
        prop_assert!((c.sensor.position() - p_fd).norm() < 1e-4 * u.sigma_position.norm(),
            "position differs by {:e}, σ = {:e}", (c.sensor.position() - p_fd).norm(), u.sigma_position.norm());
        prop_assert!((c.sensor.direction() - d_fd).norm() < 1e-4 * u.sigma_angle);
        // Stationary: the gradient of the plain problem vanishes at our estimate.
        let g = relative_gradient(&c.sensor.position(), &c.sensor.direction(), &m, &y);
        prop_assert!(g < 1e-8, "relative gradient {g:e}");
        // And the residual is no larger than at the truth (it is the least-squares minimum).
        prop_assert!(rss(&c.sensor.position(), &c.sensor.direction(), &m, &y)
            <= rss(&truth.position(), &truth.direction(), &m, &y));
    }
}

#[test]
fn a_layout_in_one_call_equals_one_sensor_at_a_time() {
    let truth = simgen::perturb_layout(
        &simgen::random_layout(9, 0.3, 11),
        &simgen::MountErrors {
            position: 0.01,
            angle: 0.05,
            bias: 0.0,
            scale: 0.0,
        },
        12,
    );
    let nominal = simgen::random_layout(9, 0.3, 11);
    let m = rich_motion(5, 120);
    let rows = sensor_outputs(&truth, &m, SensorNoise::Gaussian { sigma: 0.01 }, 3);
    let all = calibrate_layout(&nominal, &m, &rows, &CalibOptions::default());
    assert_eq!(all.len(), 9);
    for (j, r) in all.iter().enumerate() {
        let y: Vec<f64> = rows.iter().map(|row| row[j]).collect();
        let one = calibrate(&nominal.sensors()[j], &m, &y, &CalibOptions::default());
        assert_eq!(r, &one);
        let c = r.as_ref().unwrap();
        assert_eq!(c.sensor.name(), nominal.sensors()[j].name());
        // 1-cm mounting errors, 0.01 m/s² noise on 120 samples: within 5 σ of the truth.
        let err = c.sensor.position() - truth.sensors()[j].position();
        let sig = c.uncertainty.as_ref().unwrap().sigma_position;
        for k in 0..3 {
            assert!(
                err[k].abs() < 5.0 * sig[k],
                "sensor {j} axis {k}: {} vs σ {}",
                err[k],
                sig[k]
            );
        }
    }
}

#[test]
fn levenberg_marquardt_recovers_from_a_far_start() {
    let truth = kinematics::Sensor::new(
        "a",
        kinematics::Vec3::new(0.2, -0.1, 0.15),
        kinematics::Vec3::new(0.2, 0.9, -0.3),
    )
    .unwrap();
    // 8 cm and 30° off.
    let nominal = apply(
        &truth,
        &(
            kinematics::Vec3::new(0.6, 0.0, -0.8),
            0.08,
            30f64.to_radians(),
            1.0,
        ),
    );
    let m = rich_motion(9, 200);
    let y: Vec<f64> = m.iter().map(|x| truth.output(x)).collect();
    let opts = CalibOptions {
        method: Method::LevenbergMarquardt,
        ..CalibOptions::default()
    };
    let c = calibrate(&nominal, &m, &y, &opts).unwrap();
    assert!(c.converged);
    assert!((c.sensor.position() - truth.position()).norm() < 1e-10);
}

#[test]
fn a_known_noise_level_scales_the_covariance() {
    let truth = kinematics::Sensor::new(
        "a",
        kinematics::Vec3::new(0.2, -0.1, 0.15),
        kinematics::Vec3::new(0.2, 0.9, -0.3),
    )
    .unwrap();
    let m = rich_motion(2, 100);
    let y: Vec<f64> = m.iter().map(|x| truth.output(x)).collect();
    let with = |s: f64| {
        calibrate(
            &truth,
            &m,
            &y,
            &CalibOptions {
                noise_sigma: Some(s),
                ..CalibOptions::default()
            },
        )
        .unwrap()
        .uncertainty
        .unwrap()
    };
    let (a, b) = (with(0.01), with(0.02));
    assert_eq!(a.noise_sigma, 0.01);
    // σ(JᵀJ)⁻¹ᐟ²: linear in the given σ, to rounding.
    assert!((b.sigma_position - a.sigma_position * 2.0).norm() < 1e-12 * a.sigma_position.norm());
    // Per-sensor options through calibrate_layout_with.
    let layout = Layout::new(vec![truth.clone()]).unwrap();
    let rows: Vec<Vec<f64>> = y.iter().map(|v| vec![*v]).collect();
    let r = calib::calibrate_layout_with(&layout, &m, &rows, |_| CalibOptions {
        noise_sigma: Some(0.01),
        ..CalibOptions::default()
    });
    assert_eq!(
        r[0].as_ref()
            .unwrap()
            .uncertainty
            .as_ref()
            .unwrap()
            .sigma_position,
        a.sigma_position
    );
}
