//! The smoother's gains computed ahead, on a second thread, while the forward pass runs.
//!
//! The Rauch–Tung–Striebel step at sample `k` is
//! `x_s,k = x_k + G_k (x_s,k+1 − x̄_k+1)`, `P_s,k = P_k + G_k (P_s,k+1 − P̄_k+1) G_kᵀ` with the
//! gain `G_k = P_k Fᵀ P̄_k+1⁻¹` and the prediction `(x̄, P̄)_k+1` of sample `k + 1` from `k`.
//! The gain needs only the forward pass's records `k` and `k + 1` (their state and times),
//! not the smoothed state after it, and it is most of a step's cost (a 6×6 factorisation, an
//! inverse and a product). During the forward pass the second core is idle once the data are
//! read, so every [`JOB`] forward records go to a worker thread as the pass writes them (a
//! job), and the worker returns the gains of the job's records (all but its last, whose
//! successor is in the next job). The backward pass, newest first, applies a job's gains if
//! they are back by the time it gets there and computes them itself otherwise (then the worker
//! skips that job and every later one). Jobs are short so that the last one sent is back
//! before the backward pass reaches it. The gain is the same function of the same records either
//! way ([`rts_gain`]), so the smoothed output is bit for bit the same whichever thread
//! computed it.
//!
//! Memory: 36 values a record held (a forward record is 33) until the backward pass uses them,
//! for the first [`MAX_JOBS`] jobs. The worker is used only while the whole record is in
//! memory, and is dropped when the record spills to its temporary file.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};

use super::model::{Mat6, Vec6};
use super::{FWD, Step, core, linalg, unpack};

/// Values of one gain (`G` by columns).
pub(crate) const GAIN: usize = 36;
/// Records per job of the worker (a divisor of the store's block, so that a job lies in one
/// block).
pub(crate) const JOB: usize = 2048;
const _: () = assert!(super::CHUNK.is_multiple_of(JOB));
/// Jobs handed to the worker at most: the gains of the first 2¹⁹ records (151 MB), so that the
/// smoother's memory stays within the store's in-memory limit plus that (a record beyond it
/// has the rest of its gains computed by the backward pass).
pub(crate) const MAX_JOBS: usize = (1 << 19) / JOB;

/// The RTS gain `G = P Fᵀ P̄⁻¹` of the step from `cur` over `dt`; `None` when the prediction's
/// covariance is not positive definite.
pub(crate) fn rts_gain(cur: &Step, dt: f64, tau: f64, q: f64) -> Option<Mat6> {
    let (_, pbar) = core::predict(&cur.x, &cur.p, dt, tau, q);
    let pinv = linalg::Chol6::new(&pbar)?.inverse();
    // P Fᵀ = (F P)ᵀ, and F P adds u × the rows of the Ω̇ block to those of Ω.
    let u = dt / tau;
    let mut pft = cur.p;
    for j in 0..3 {
        for i in 0..6 {
            pft[(i, j)] += u * cur.p[(i, j + 3)];
        }
    }
    Some(linalg::mul(&pft, &pinv))
}

/// The RTS step at `cur` with its gain `g`, from the smoothed `(x_s, P_s)` of the next sample
/// (`dt` later); `None` when the result is not finite.
pub(crate) fn rts_apply(
    cur: &Step,
    dt: f64,
    tau: f64,
    q: f64,
    g: &Mat6,
    xs1: &Vec6,
    ps1: &Mat6,
) -> Option<(Vec6, Mat6)> {
    let (xbar, pbar) = core::predict(&cur.x, &cur.p, dt, tau, q);
    let xs = cur.x + g * (xs1 - xbar);
    let ps = cur.p + linalg::sandwich(g, &(ps1 - pbar));
    core::all_finite(&xs, &ps).then_some((xs, ps))
}

/// The gains of the records of a job (`FWD` values each), record `i` to `i + 1`, into `out`
/// (`GAIN` values each, NaN where there is none: [`rts_apply`] with a NaN gain is not finite,
/// as the step without a gain is not taken). Stops early (returns `false`) when `stop()`.
pub(crate) fn job_gains(
    records: &[f64],
    tau: f64,
    q: f64,
    out: &mut Vec<f64>,
    stop: &dyn Fn() -> bool,
) -> bool {
    out.clear();
    let n = records.len() / FWD;
    for i in 0..n.saturating_sub(1) {
        if i % 1024 == 0 && stop() {
            return false;
        }
        let cur = unpack(&records[i * FWD..(i + 1) * FWD]);
        let dt = records[(i + 1) * FWD] - cur.t;
        match rts_gain(&cur, dt, tau, q) {
            Some(g) => out.extend_from_slice(g.as_slice()),
            None => out.extend(std::iter::repeat_n(f64::NAN, GAIN)),
        }
    }
    true
}

/// Forward records for the worker.
struct Job {
    index: usize,
    records: Vec<f64>,
    tau: f64,
    q: f64,
}

/// The worker and the gains it has returned.
#[derive(Debug)]
pub(crate) struct Ahead {
    to: Option<Sender<Job>>,
    from: Receiver<(usize, Vec<f64>)>,
    /// Jobs from this index on are not wanted any more (the backward pass got there first,
    /// or the record spilled): the worker skips them.
    wanted_below: Arc<AtomicUsize>,
    /// The gains back, by job.
    back: Vec<Option<Vec<f64>>>,
}

impl Ahead {
    /// Starts the worker; `None` when the thread cannot be started (the backward pass then
    /// computes every gain itself).
    pub(crate) fn start() -> Option<Self> {
        let (to, jobs) = channel::<Job>();
        let (done, from) = channel();
        let wanted_below = Arc::new(AtomicUsize::new(usize::MAX));
        let wanted = Arc::clone(&wanted_below);
        std::thread::Builder::new()
            .name("smoother gains".into())
            .spawn(move || {
                for job in jobs {
                    let stop = || job.index >= wanted.load(Ordering::Relaxed);
                    if stop() {
                        continue;
                    }
                    let mut gains = Vec::with_capacity(job.records.len() / FWD * GAIN);
                    if job_gains(&job.records, job.tau, job.q, &mut gains, &stop)
                        && done.send((job.index, gains)).is_err()
                    {
                        return;
                    }
                }
            })
            .ok()?;
        Some(Self {
            to: Some(to),
            from,
            wanted_below,
            back: Vec::new(),
        })
    }

    /// Hands job `index` (its records, copied) to the worker.
    pub(crate) fn send(&mut self, index: usize, records: &[f64], tau: f64, q: f64) {
        if let Some(to) = &self.to {
            let job = Job {
                index,
                records: records.to_vec(),
                tau,
                q,
            };
            if to.send(job).is_err() {
                // The worker is gone (it cannot fail but by a bug): no more gains from it.
                self.to = None;
            }
        }
    }

    /// No more jobs: the worker finishes those it has and ends.
    pub(crate) fn close(&mut self) {
        self.to = None;
    }

    /// The gains of job `job` if the worker has returned them; otherwise `None`, and the
    /// worker skips this job and every later one (the caller computes them).
    pub(crate) fn take(&mut self, job: usize) -> Option<Vec<f64>> {
        while let Ok((b, gains)) = self.from.try_recv() {
            if self.back.len() <= b {
                self.back.resize(b + 1, None);
            }
            self.back[b] = Some(gains);
        }
        let got = self.back.get_mut(job).and_then(Option::take);
        if got.is_none() {
            self.wanted_below.fetch_min(job, Ordering::Relaxed);
        }
        got
    }
}

impl Drop for Ahead {
    fn drop(&mut self) {
        // Whatever the worker still has is not wanted.
        self.wanted_below.store(0, Ordering::Relaxed);
    }
}

#[cfg(test)]
impl Ahead {
    /// Waits until the worker has ended (after [`Ahead::close`]) and keeps what it returned.
    fn wait(&mut self) {
        while let Ok((b, gains)) = self.from.recv() {
            if self.back.len() <= b {
                self.back.resize(b + 1, None);
            }
            self.back[b] = Some(gains);
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::RngExt;

    use super::*;
    use crate::kalman::pack;

    /// Forward records of a random walk: states with positive definite covariances at
    /// uneven times, one of them with a covariance whose prediction is not positive definite.
    fn records(n: usize) -> Vec<f64> {
        let mut rng = simgen::rng(23, simgen::Stream::Design);
        let mut out = Vec::with_capacity(n * FWD);
        let mut t = 0.0;
        for k in 0..n {
            let a = Mat6::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let mut p = a * a.transpose() * 1e-3 + Mat6::identity() * 1e-6;
            if k == 7 {
                p = -p;
            }
            let s = Step {
                t,
                x: Vec6::from_fn(|_, _| rng.random_range(-3.0..3.0)),
                p,
                d: kinematics::Vec3::zeros(),
                flag: 0,
                nis: 1.0,
            };
            let mut rec = [0.0; FWD];
            pack(&s, &mut rec);
            out.extend_from_slice(&rec);
            t += 0.002 * rng.random_range(0.5..1.5);
        }
        out
    }

    /// The worker's gains are those of `rts_gain` on the calling thread, bit for bit, and the
    /// smoothing step with a gain computed ahead is the step `rts` takes.
    #[test]
    fn gains_computed_ahead_are_the_gains_bit_for_bit() {
        let (tau, q) = (0.002, 3.0);
        let recs = records(2 * JOB);
        let mut ahead = Ahead::start().expect("a thread");
        for j in 0..2 {
            ahead.send(j, &recs[j * JOB * FWD..(j + 1) * JOB * FWD], tau, q);
        }
        ahead.close();
        ahead.wait();
        let mut none = 0;
        for j in 0..2 {
            let gains = ahead.take(j).expect("both jobs back");
            assert_eq!(gains.len(), (JOB - 1) * GAIN);
            for i in 0..JOB - 1 {
                let k = j * JOB + i;
                let cur = unpack(&recs[k * FWD..(k + 1) * FWD]);
                let dt = recs[(k + 1) * FWD] - cur.t;
                let got = &gains[i * GAIN..(i + 1) * GAIN];
                match rts_gain(&cur, dt, tau, q) {
                    Some(g) => {
                        for (a, b) in got.iter().zip(g.as_slice()) {
                            assert_eq!(a.to_bits(), b.to_bits(), "record {k}");
                        }
                        let nx = unpack(&recs[(k + 1) * FWD..(k + 2) * FWD]);
                        let ahead_step = rts_apply(&cur, dt, tau, q, &g, &nx.x, &nx.p);
                        let step = super::super::rts(&cur, dt, tau, q, &nx.x, &nx.p);
                        assert_eq!(ahead_step, step, "record {k}");
                    }
                    None => {
                        none += 1;
                        assert!(got.iter().all(|v| v.is_nan()), "record {k}");
                        let nx = unpack(&recs[(k + 1) * FWD..(k + 2) * FWD]);
                        let g = Mat6::from_column_slice(got);
                        assert_eq!(rts_apply(&cur, dt, tau, q, &g, &nx.x, &nx.p), None);
                    }
                }
            }
        }
        assert_eq!(none, 1, "the record with a negative covariance has no gain");
    }

    /// A job the backward pass asked for before it was back is skipped by the worker, and so
    /// is every later one.
    #[test]
    fn a_job_taken_before_it_is_back_is_skipped() {
        let recs = records(JOB);
        let mut ahead = Ahead::start().expect("a thread");
        // Not sent yet: the caller computes it, and the worker is told so.
        assert!(ahead.take(3).is_none());
        for j in [1, 3, 4] {
            ahead.send(j, &recs, 0.002, 3.0);
        }
        ahead.close();
        ahead.wait();
        assert!(ahead.take(1).is_some());
        assert!(ahead.back.iter().skip(3).all(Option::is_none));
    }

    /// A smoother whose every job is back before its backward pass (so that every gain but
    /// the jobs' last records' comes from the worker) gives the single-threaded estimates bit
    /// for bit.
    #[test]
    fn a_smoother_on_gains_computed_ahead_is_the_serial_smoother() {
        use crate::kalman::{KalmanOptions, Smoother};
        use crate::sequence::Estimator;
        let layout = simgen::random_layout(12, 0.3, 77);
        let opts = simgen::MotionOptions {
            samples: 3 * JOB + 300,
            dt: 0.002,
            initial_rate: kinematics::Vec3::new(1.0, -2.0, 0.5),
            integrator: simgen::Integrator::Exact,
            seed: 5,
            ..simgen::MotionOptions::default()
        };
        let p = simgen::MotionProfile::random_sines(5, 3, 2.0, 10.0, 2.0);
        let rec = simgen::generate_motion(&p, &opts).unwrap();
        let ys = simgen::sensor_outputs(
            &layout,
            &rec.motion,
            simgen::SensorNoise::Gaussian { sigma: 0.01 },
            9,
        );
        let smoother = |serial| {
            let o = KalmanOptions {
                initial_rate: Some(opts.initial_rate),
                noise: Some(vec![0.01; 12]),
                jerk: Some(1e3),
                serial,
                ..KalmanOptions::default()
            };
            let mut s = Smoother::new(&layout, &o).unwrap();
            let mut none = Vec::new();
            for (t, y) in rec.t.iter().zip(&ys) {
                s.push(*t, y, &mut none).unwrap();
            }
            s.end_forward().unwrap();
            s
        };
        let mut one = smoother(true);
        assert!(one.ahead.is_none());
        let mut two = smoother(false);
        let ahead = two.ahead.as_mut().expect("the worker started");
        ahead.wait();
        assert_eq!(
            ahead.back.iter().flatten().count(),
            3,
            "every full job back"
        );
        let mut a = Vec::new();
        let mut b = Vec::new();
        one.backward(&mut |_, o| {
            a.push(*o);
            Ok(())
        })
        .unwrap();
        two.backward(&mut |_, o| {
            b.push(*o);
            Ok(())
        })
        .unwrap();
        assert_eq!(a.len(), rec.t.len());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.t.to_bits(), y.t.to_bits());
            for (u, v) in x.motion.to_array().iter().zip(y.motion.to_array().iter()) {
                assert_eq!(u.to_bits(), v.to_bits(), "t = {}", x.t);
            }
            for (u, v) in x.diag.iter().zip(&y.diag) {
                assert_eq!(u.to_bits(), v.to_bits(), "t = {}", x.t);
            }
        }
    }
}
