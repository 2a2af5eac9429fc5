//! Throughput of the `filter` and `smoother` estimators at N = 12 on one core: a 20 000-sample
//! record (500 Hz smooth motion, σ = 0.01 m/s²) through a fresh estimator per iteration, with
//! the jerk density, the noise and the initial rate given (the per-sample cost), and with
//! everything chosen from the record (the default path: q search and sign hypotheses); the
//! default path also on 100 000 samples (the length of the end-to-end comparison).
//!
//! Run: `BENCH_CLOCK=cpu cargo bench -p recon --bench kalman -- --warm-up-time 1
//! --measurement-time 5`. `BENCH_CLOCK=cpu` measures the thread's CPU time instead of wall time
//! (this machine is shared and loaded).

use testkit::cpu_clock;

use std::hint::black_box;

use criterion::measurement::Measurement;
use criterion::{BenchmarkId, Criterion, Throughput};
use kinematics::{Layout, Vec3};
use recon::kalman::{Filter, KalmanOptions, Smoother};
use recon::{Estimator, Output};
use simgen::{Integrator, MotionOptions, MotionProfile, SensorNoise, generate_motion};

/// A record of `samples` samples: time, outputs, true initial rate.
fn record(layout: &Layout, samples: usize) -> (Vec<f64>, Vec<Vec<f64>>, Vec3) {
    let opts = MotionOptions {
        samples,
        dt: 2e-3,
        initial_rate: Vec3::new(1.0, -2.0, 0.5),
        integrator: Integrator::Exact,
        seed: 3,
        ..MotionOptions::default()
    };
    let rec = generate_motion(&MotionProfile::random_sines(3, 3, 10.0, 5.0, 2.0), &opts)
        .expect("valid profile");
    let data = simgen::sensor_outputs(
        layout,
        &rec.motion,
        SensorNoise::Gaussian { sigma: 0.01 },
        5,
    );
    (rec.t, data, rec.motion[0].ang_rate)
}

fn drive(est: &mut dyn Estimator, t: &[f64], data: &[Vec<f64>], out: &mut Vec<Output>) -> usize {
    out.clear();
    for (t, y) in t.iter().zip(data) {
        est.push(*t, black_box(y), out).expect("finite data");
    }
    est.finish(out).expect("finish");
    out.len()
}

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>) {
    let layout = simgen::random_layout(12, 0.3, 11);
    let given = |w0: Vec3| KalmanOptions {
        initial_rate: Some(w0),
        noise: Some(vec![0.01; 12]),
        jerk: Some(1e3),
        prior: None,
        serial: true,
    };
    // Everything chosen from the record, on this thread alone (the targets are for one core;
    // `reconstruct` on one file splits the tuning over two threads).
    let default = KalmanOptions {
        serial: true,
        ..KalmanOptions::default()
    };
    for samples in [20_000usize, 100_000] {
        let (t, data, w0) = record(&layout, samples);
        let mut group = c.benchmark_group(format!("kalman/{samples}"));
        group.throughput(Throughput::Elements(samples as u64));
        group.sample_size(10);
        let mut out: Vec<Output> = Vec::with_capacity(samples);
        let g = given(w0);
        let cases: &[(&str, &KalmanOptions)] = if samples == 20_000 {
            &[("given", &g), ("default", &default)]
        } else {
            &[("default", &default)]
        };
        for (label, o) in cases {
            group.bench_function(BenchmarkId::new("filter", label), |b| {
                b.iter(|| {
                    let mut f = Filter::new(&layout, o).expect("layout serves");
                    black_box(drive(&mut f, &t, &data, &mut out))
                })
            });
            group.bench_function(BenchmarkId::new("smoother", label), |b| {
                b.iter(|| {
                    let mut s = Smoother::new(&layout, o).expect("layout serves");
                    black_box(drive(&mut s, &t, &data, &mut out))
                })
            });
        }
        group.finish();
    }
}

fn main() {
    cpu_clock::run_bench(bench, bench);
}
