//! Closed form against the general solvers on the same layout and data: one group, throughput
//! in samples per second (the ratio is quoted in `docs/layouts.md` and `docs/benchmarks.md`),
//! and the 3-2-2-2 closed form once more on a noisy record.
//! `BENCH_CLOCK=cpu` measures the thread's CPU time instead of wall time (a loaded machine).

use testkit::cpu_clock;

use std::hint::black_box;

use criterion::measurement::Measurement;
use criterion::{BatchSize, Criterion, Throughput};
use kinematics::{Layout, Vec3};
use recon::{Options, Solver};

const SAMPLES: usize = 500;

fn record(layout: &Layout) -> (Vec<f64>, Vec<Vec<f64>>, Vec3) {
    record_with(layout, simgen::SensorNoise::None)
}

fn record_with(layout: &Layout, noise: simgen::SensorNoise) -> (Vec<f64>, Vec<Vec<f64>>, Vec3) {
    let profile = simgen::MotionProfile::random_sines(3, 3, 15.0, 30.0, 2.0);
    let opts = simgen::MotionOptions {
        samples: SAMPLES,
        dt: 0.002,
        initial_rate: Vec3::new(1.0, -2.0, 0.5),
        integrator: simgen::Integrator::Exact,
        ..simgen::MotionOptions::paper()
    };
    let rec = simgen::generate_motion(&profile, &opts).expect("valid profile");
    let data = simgen::sensor_outputs(layout, &rec.motion, noise, 0);
    (rec.t, data, opts.initial_rate)
}

fn run(mut s: Box<dyn Solver>, t: &[f64], data: &[Vec<f64>]) -> f64 {
    let mut acc = 0.0;
    for (ti, y) in t.iter().zip(data) {
        acc += s
            .step(*ti, black_box(y))
            .expect("finite data")
            .motion
            .ang_rate
            .x;
    }
    acc
}

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>) {
    let mut g = c.benchmark_group("closed_form_vs_general");
    g.throughput(Throughput::Elements(SAMPLES as u64));
    let cases = [
        (
            "ballistometer",
            layouts::ballistometer(0.1, 0.03).expect("valid"),
        ),
        ("3-2-2-2", layouts::three_two_two_two(0.1).expect("valid")),
    ];
    for (name, layout) in &cases {
        let (t, data, w0) = record(layout);
        let opts = Options::new().with_initial_rate(w0);
        for solver in [*name, "pencil", "auto"] {
            let id = format!("{name}/solver={solver}");
            g.bench_function(id, |b| {
                b.iter_batched(
                    || match layouts::build_solver(solver, layout, &opts) {
                        Some(s) => s.expect("the layout is the arrangement"),
                        None => recon::build_solver(solver, layout, &opts).expect("9 sensors"),
                    },
                    |s| run(s, &t, &data),
                    BatchSize::SmallInput,
                )
            });
        }
    }
    // The closed form under noise (σ = 0.01 m/s², given to the solver): the update's loop
    // rather than its shortcut near the prediction.
    let sigma = 0.01;
    let layout = layouts::three_two_two_two(0.1).expect("valid");
    let (t, data, w0) = record_with(&layout, simgen::SensorNoise::Gaussian { sigma });
    let opts = Options::new()
        .with_initial_rate(w0)
        .with_noise(vec![sigma; 9]);
    g.bench_function("3-2-2-2-noisy/solver=3-2-2-2", |b| {
        b.iter_batched(
            || {
                layouts::build_solver("3-2-2-2", &layout, &opts)
                    .expect("a closed form")
                    .expect("the layout is the arrangement")
            },
            |s| run(s, &t, &data),
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

fn main() {
    cpu_clock::run_bench(bench, bench);
}
