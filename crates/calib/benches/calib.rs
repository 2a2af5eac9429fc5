//! Criterion bench: calibration of one sensor (Gauss–Newton, five unknowns, noisy data) from
//! 100, 1 000 and 100 000 samples of a rich motion.

use calib::{CalibOptions, calibrate};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use kinematics::{Layout, Sensor, Vec3};
use simgen::{MotionOptions, MotionProfile, SensorNoise, generate_motion, sensor_outputs};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let truth = Sensor::new("a1", Vec3::new(0.3, 0.0, 0.0), Vec3::y()).unwrap();
    let r = Vec3::new(0.9985, 0.0272, 0.0470);
    let nominal = Sensor::new(
        "a1",
        r / r.norm() * 0.3111,
        Vec3::new(-0.1766, 0.9810, 0.0801),
    )
    .unwrap();
    let layout = Layout::new(vec![truth]).unwrap();
    let mut group = c.benchmark_group("calibrate");
    group.sample_size(10);
    for n in [100usize, 1_000, 100_000] {
        let opts = MotionOptions {
            samples: n,
            dt: 0.01,
            initial_rate: Vec3::new(1.0, -0.7, 0.5),
            ..MotionOptions::paper()
        };
        let m = generate_motion(&MotionProfile::random_sines(7, 3, 3.0, 4.0, 2.0), &opts)
            .unwrap()
            .motion;
        let y: Vec<f64> = sensor_outputs(&layout, &m, SensorNoise::Gaussian { sigma: 0.01 }, 1)
            .into_iter()
            .map(|row| row[0])
            .collect();
        group.bench_with_input(BenchmarkId::new("samples", n), &n, |b, _| {
            b.iter(|| calibrate(black_box(&nominal), &m, &y, &CalibOptions::default()).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
