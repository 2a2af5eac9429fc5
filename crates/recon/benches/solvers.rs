//! Throughput of every reconstruction solver (one sample per iteration, solver state carried),
//! at N = 9, 12 and 24 on a seeded random layout and a smooth seeded record.
//!
//! Run: `cargo bench -p recon --bench solvers -- --warm-up-time 1 --measurement-time 3`.
//! `BENCH_CLOCK=cpu` measures the thread's CPU time instead of wall time (a loaded machine).
//! To add a solver, add its name to `SOLVERS` (it must be known to `recon::build_solver`).

use testkit::cpu_clock;

use std::hint::black_box;

use criterion::measurement::Measurement;
use criterion::{BenchmarkId, Criterion, Throughput};
use kinematics::Vec3;
use recon::{Options, build_solver};
use simgen::{Integrator, MotionOptions, MotionProfile, generate_motion};

/// Solvers in the group: one line per solver.
const SOLVERS: &[&str] = &["auto", "pencil", "vreeburg", "ml", "linear"];
/// Layout sizes.
const SIZES: [usize; 3] = [9, 12, 24];
/// Samples of the record replayed in a loop.
const SAMPLES: usize = 2000;

fn solvers<M: Measurement + 'static>(c: &mut Criterion<M>) {
    let mut group = c.benchmark_group("solvers");
    group.throughput(Throughput::Elements(1));
    let opts = MotionOptions {
        samples: SAMPLES,
        dt: 1e-3,
        initial_rate: Vec3::new(1.0, -2.0, 0.5),
        integrator: Integrator::Exact,
        seed: 3,
        ..MotionOptions::default()
    };
    let rec = generate_motion(&MotionProfile::random_sines(3, 3, 10.0, 20.0, 2.0), &opts)
        .expect("valid profile");
    for &n in &SIZES {
        let layout = simgen::random_layout(n, 0.3, 11);
        let data: Vec<Vec<f64>> = rec.motion.iter().map(|m| layout.outputs(m)).collect();
        for &name in SOLVERS {
            let o = Options::new().with_initial_rate(rec.motion[0].ang_rate);
            let Ok(mut solver) = build_solver(name, &layout, &o) else {
                continue;
            };
            let mut i = 0usize;
            let mut t0 = 0.0;
            group.bench_with_input(
                BenchmarkId::new(name, format!("n_sensors={n}")),
                &n,
                |b, _| {
                    b.iter(|| {
                        // Replay the record; time keeps increasing across laps.
                        let k = i % SAMPLES;
                        if k == 0 && i > 0 {
                            t0 += SAMPLES as f64 * 1e-3;
                            solver = build_solver(name, &layout, &o).expect("built above");
                            t0 = 0.0;
                        }
                        i += 1;
                        black_box(solver.step(t0 + rec.t[k], black_box(&data[k])).ok())
                    })
                },
            );
        }
    }
    group.finish();
}

fn main() {
    cpu_clock::run_bench(solvers, solvers);
}
