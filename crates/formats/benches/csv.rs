//! CSV throughput of the data reader and the motion writer on a 12-sensor record like
//! `gyrofree simulate` writes (shortest round-trip numbers), in bytes per second; and the
//! number parser and formatter against the standard library's (quoted in
//! `docs/benchmarks.md`). `BENCH_CLOCK=cpu` measures the thread's CPU time instead of wall time
//! (for a loaded machine).

use testkit::cpu_clock;

use std::hint::black_box;

use criterion::measurement::Measurement;
use criterion::{Criterion, Throughput};
use formats::{DataMatch, DataReader, DataWriter, MotionWriter};
use kinematics::{Layout, Motion, Sensor, Vec3};

const ROWS: usize = 20_000;
const SENSORS: usize = 12;

/// A deterministic stream of values of the size and digit count of simulated outputs.
fn values(n: usize) -> Vec<f64> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 40.0
        })
        .collect()
}

fn layout() -> Layout {
    let dirs = [Vec3::x(), Vec3::y(), Vec3::z()];
    Layout::new(
        (0..SENSORS)
            .map(|i| {
                Sensor::new(
                    format!("a{i}"),
                    Vec3::new(i as f64 * 0.01, 0.1, -0.05),
                    dirs[i % 3],
                )
                .expect("valid sensor")
            })
            .collect(),
    )
    .expect("distinct names")
}

fn data_csv(layout: &Layout) -> Vec<u8> {
    let v = values(ROWS * SENSORS);
    let mut w = DataWriter::new(Vec::new(), layout.names()).expect("valid names");
    for (i, row) in v.chunks(SENSORS).enumerate() {
        w.write(i as f64 * 1e-3, row).expect("in memory");
    }
    w.finish().expect("in memory")
}

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>) {
    let layout = layout();
    let csv = data_csv(&layout);
    let mut g = c.benchmark_group("csv");
    g.throughput(Throughput::Bytes(csv.len() as u64));
    g.bench_function("read_data_12", |b| {
        b.iter(|| {
            let mut r = DataReader::new(csv.as_slice(), "bench", &layout, DataMatch::default())
                .expect("valid header");
            let mut row = [0.0; SENSORS];
            let mut acc = 0.0;
            while let Some(t) = r.next_into(&mut row).expect("valid rows") {
                acc += t + row[SENSORS - 1];
            }
            acc
        })
    });
    let v = values(ROWS * 12);
    let motions: Vec<Motion> = v
        .chunks(9)
        .take(ROWS)
        .map(|c| Motion::from_array(c.try_into().expect("nine")))
        .collect();
    let mut out = Vec::with_capacity(csv.len() * 2);
    {
        let mut w = MotionWriter::new(&mut out, &["branches", "separation"]).expect("memory");
        for (i, m) in motions.iter().enumerate() {
            w.write(i as f64 * 1e-3, m, &[2.0, 1.5]).expect("memory");
        }
    }
    g.throughput(Throughput::Bytes(out.len() as u64));
    g.bench_function("write_motion_12", |b| {
        b.iter(|| {
            out.clear();
            let mut w = MotionWriter::new(&mut out, &["branches", "separation"]).expect("memory");
            for (i, m) in motions.iter().enumerate() {
                w.write(i as f64 * 1e-3, m, &[2.0, 1.5]).expect("memory");
            }
            w.finish().expect("memory").len()
        })
    });
    g.finish();

    let nums = values(100_000);
    let text: Vec<String> = nums.iter().map(|x| formats::fmt_f64(*x)).collect();
    let mut g = c.benchmark_group("number");
    g.throughput(Throughput::Elements(nums.len() as u64));
    g.bench_function("parse/std", |b| {
        b.iter(|| {
            text.iter()
                .map(|s| black_box(s.as_str()).parse::<f64>().expect("number"))
                .sum::<f64>()
        })
    });
    g.bench_function("parse/fast-float2", |b| {
        b.iter(|| {
            text.iter()
                .map(|s| fast_float2::parse::<f64, _>(black_box(s.as_bytes())).expect("number"))
                .sum::<f64>()
        })
    });
    g.bench_function("parse/formats", |b| {
        b.iter(|| {
            text.iter()
                .map(|s| formats::parse_f64(black_box(s.as_bytes())).expect("number"))
                .sum::<f64>()
        })
    });
    let mut buf = Vec::with_capacity(3_000_000);
    g.bench_function("format/std", |b| {
        b.iter(|| {
            use std::io::Write;
            buf.clear();
            for x in &nums {
                write!(buf, "{}", black_box(*x)).expect("memory");
            }
            buf.len()
        })
    });
    g.bench_function("format/ryu", |b| {
        b.iter(|| {
            buf.clear();
            let mut r = ryu::Buffer::new();
            for x in &nums {
                buf.extend_from_slice(r.format_finite(black_box(*x)).as_bytes());
            }
            buf.len()
        })
    });
    g.bench_function("format/zmij", |b| {
        b.iter(|| {
            buf.clear();
            let mut z = zmij::Buffer::new();
            for x in &nums {
                buf.extend_from_slice(z.format_finite(black_box(*x)).as_bytes());
            }
            buf.len()
        })
    });
    // Values of the outputs' size, and small values in exponent form (the 1-σ columns of a
    // reconstruction of precise data).
    let small: Vec<f64> = nums.iter().map(|x| x * 1e-9).collect();
    for (name, values) in [("format/formats", &nums), ("format/formats-small", &small)] {
        g.bench_function(name, |b| {
            b.iter(|| {
                buf.clear();
                for x in values {
                    formats::write_f64(&mut buf, black_box(*x));
                }
                buf.len()
            })
        });
    }
    g.finish();
}

fn main() {
    cpu_clock::run_bench(bench, bench);
}
