//! The reported 1-σ against the spread over noise draws (the 20 % criterion), on the
//! paper's sensor with all seven unknowns.

use calib::{CalibOptions, calibrate};
use kinematics::{Layout, Sensor, Vec3};
use simgen::{SensorNoise, sensor_outputs};

use crate::common::rich_motion;

#[test]
fn empirical_spread_matches_reported_sigma_within_20_percent() {
    let truth = Sensor::with_errors("a1", Vec3::new(0.3, 0.0, 0.0), Vec3::y(), 0.05, 1.01).unwrap();
    let r = Vec3::new(0.9985, 0.0272, 0.0470);
    let nominal = Sensor::new(
        "a1",
        r / r.norm() * 0.3111,
        Vec3::new(-0.1766, 0.9810, 0.0801),
    )
    .unwrap();
    let m = rich_motion(21, 200);
    let layout = Layout::new(vec![truth.clone()]).unwrap();
    let opts = CalibOptions {
        estimate_bias: true,
        estimate_scale: true,
        ..CalibOptions::default()
    };
    const DRAWS: usize = 300;
    // Parameters: R x, y, z; s x, z (s_y = √(1 − …) moves at second order); bias; scale.
    let mut est = vec![[0.0; 7]; DRAWS];
    let mut sig = vec![[0.0; 7]; DRAWS];
    for d in 0..DRAWS {
        let y: Vec<f64> = sensor_outputs(
            &layout,
            &m,
            SensorNoise::Gaussian { sigma: 0.05 },
            1000 + d as u64,
        )
        .into_iter()
        .map(|row| row[0])
        .collect();
        let c = calibrate(&nominal, &m, &y, &opts).unwrap();
        assert!(c.converged);
        let u = c.uncertainty.unwrap();
        let (p, s) = (c.sensor.position(), c.sensor.direction());
        est[d] = [p.x, p.y, p.z, s.x, s.z, c.sensor.bias(), c.sensor.scale()];
        sig[d] = [
            u.sigma_position.x,
            u.sigma_position.y,
            u.sigma_position.z,
            u.sigma_direction.x,
            u.sigma_direction.z,
            u.sigma_bias.unwrap(),
            u.sigma_scale.unwrap(),
        ];
    }
    for k in 0..7 {
        let mean = est.iter().map(|e| e[k]).sum::<f64>() / DRAWS as f64;
        let sd =
            (est.iter().map(|e| (e[k] - mean).powi(2)).sum::<f64>() / (DRAWS - 1) as f64).sqrt();
        let reported = (sig.iter().map(|s| s[k] * s[k]).sum::<f64>() / DRAWS as f64).sqrt();
        // With 300 draws the sample standard deviation itself scatters by 1/√600 ≈ 4 %; 20 % is
        // the criterion.
        let ratio = sd / reported;
        assert!(
            (ratio - 1.0).abs() < 0.2,
            "parameter {k}: empirical {sd:e}, reported {reported:e}"
        );
    }
}
