//! A criterion measurement of the benchmark thread's CPU time instead of wall time, for a
//! machine shared with other work: the time the thread actually ran, so "one core" throughput
//! does not drop with the load of other processes. Selected by `BENCH_CLOCK=cpu`.

use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};

/// CPU time of the calling thread (`CLOCK_THREAD_CPUTIME_ID`), formatted like wall time.
pub struct ThreadCpu(WallTime);

impl Default for ThreadCpu {
    fn default() -> Self {
        Self(WallTime)
    }
}

impl Measurement for ThreadCpu {
    type Intermediate = cpu_time::ThreadTime;
    type Value = Duration;

    fn start(&self) -> Self::Intermediate {
        cpu_time::ThreadTime::now()
    }
    fn end(&self, i: Self::Intermediate) -> Self::Value {
        i.elapsed()
    }
    fn add(&self, v1: &Self::Value, v2: &Self::Value) -> Self::Value {
        *v1 + *v2
    }
    fn zero(&self) -> Self::Value {
        Duration::ZERO
    }
    fn to_f64(&self, value: &Self::Value) -> f64 {
        value.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        self.0.formatter()
    }
}

/// Whether `BENCH_CLOCK=cpu` asks for CPU time.
pub fn cpu_clock() -> bool {
    std::env::var("BENCH_CLOCK").is_ok_and(|v| v == "cpu")
}

/// The `main` of a bench that honours `BENCH_CLOCK`: `cpu` (the bench under [`ThreadCpu`])
/// when [`cpu_clock`] asks for it, else `wall` (wall time); then criterion's final summary.
/// Pass the bench's generic function twice: `run_bench(bench, bench)`.
pub fn run_bench(
    wall: impl FnOnce(&mut criterion::Criterion<WallTime>),
    cpu: impl FnOnce(&mut criterion::Criterion<ThreadCpu>),
) {
    if cpu_clock() {
        let mut c = criterion::Criterion::default()
            .with_measurement(ThreadCpu::default())
            .configure_from_args();
        cpu(&mut c);
        c.final_summary();
    } else {
        let mut c = criterion::Criterion::default().configure_from_args();
        wall(&mut c);
        c.final_summary();
    }
}
