//! The streaming pipeline of `reconstruct`: a data file read in chunks of rows, every row
//! pushed through an [`Estimator`] (by its [`Driver`]), every estimate written as a motion row.
//!
//! With [`Mode::Threads`] the three stages overlap on separate threads: a reader thread parses
//! chunks of [`CHUNK_ROWS`] rows, the calling thread solves, a writer thread formats (and the
//! calling thread formats a chunk itself whenever the writer has [`WRITER_QUEUE`] waiting
//! already, so at the end of a smoother's record both format); chunks go
//! through bounded channels ([`IN_FLIGHT`] each way) and are recycled, so memory is constant for
//! an estimator that emits as it goes (a smoother holds its record itself). [`Mode::Inline`]
//! runs the same stages one after the other on the calling thread (used when a batch already
//! keeps every core busy with whole files). Both modes write the same bytes, and report the
//! first failure in file order: a bad row is reported after every row before it was solved.

use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, Sender, SyncSender, TrySendError, channel, sync_channel};

use formats::{DataReader, FormatError, MotionWriter, format_motion_row};
use recon::{Driver, Estimator, Output, ReconError};

use crate::error::{CliError, CliResult};
use crate::progress::Progress;

/// Rows per chunk between the stages.
pub const CHUNK_ROWS: usize = 2048;
/// Chunks in flight between two stages.
pub const IN_FLIGHT: usize = 4;
/// Batches the solver thread leaves queued for the writer before it formats one itself.
///
/// With one, the writer runs dry whenever the solver has other work between two batches: the
/// writer soon has a batch queued, the solver formats the next (a full formatting time), and
/// the writer, done with its own, waits for the batch after that. With two queued the writer
/// always has the next batch at hand when it finishes one. (Measured when the smoother still
/// handed out its estimates during its backward pass: the solver formatted 39–57 k of 100 k
/// rows with one, where its share was about a fifth, and 25–33 k with two.)
pub const WRITER_QUEUE: usize = 2;
/// Rows per batch of the estimates an estimator hands out at the end of its record (its
/// chunks, 2¹⁴ rows for the smoother, are cut to this size): fine enough that the writer's
/// last batches (it may hold [`WRITER_QUEUE`] of them when the solver is done) are a small
/// tail, and that the two threads share the formatting evenly meanwhile.
pub const FLUSH_ROWS: usize = 512;

/// How the stages run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Reader, estimator and writer on three threads.
    Threads,
    /// All three on the calling thread.
    Inline,
}

/// A chunk of rows read: times, values (row-major, one row per sample), their lines, and the
/// error that ended reading after them, if any.
struct Chunk {
    t: Vec<f64>,
    y: Vec<f64>,
    lines: Vec<u64>,
    error: Option<FormatError>,
}

impl Chunk {
    fn new(width: usize) -> Self {
        Self {
            t: Vec::with_capacity(CHUNK_ROWS),
            y: vec![0.0; CHUNK_ROWS * width],
            lines: Vec::with_capacity(CHUNK_ROWS),
            error: None,
        }
    }

    /// Reads up to [`CHUNK_ROWS`] rows; `false` when there was nothing left to read (no row,
    /// no error).
    fn fill<R: std::io::Read>(&mut self, reader: &mut DataReader<R>, width: usize) -> bool {
        self.t.clear();
        self.lines.clear();
        self.error = None;
        self.y.resize(CHUNK_ROWS * width, 0.0);
        let before = reader.samples();
        for row in self.y.chunks_exact_mut(width) {
            match reader.next_into(row) {
                Ok(Some(t)) => {
                    self.t.push(t);
                    self.lines.push(reader.line());
                }
                Ok(None) => break,
                Err(e) => {
                    self.error = Some(e);
                    break;
                }
            }
        }
        if before < 2
            && let Some(dt) = reader.first_interval()
        {
            crate::plausible::warn_slow_times(reader.path(), dt);
        }
        !(self.t.is_empty() && self.error.is_none())
    }
}

/// What goes to the writer thread, in file order: estimates for it to format, or rows the
/// solver thread formatted itself because the writer was behind (its queue full), with their
/// number. Formatting is the writer's largest cost (18 shortest round-trip numbers a row for
/// the smoother); this way both threads format when the solver has nothing else to do, as at
/// the end of a smoother's record, and the bytes are the same either way.
enum Batch {
    Rows(Vec<Output>),
    Text(Vec<u8>, u64),
}

/// The solver side of the channel to the writer, with the buffers it recycles.
struct ToWriter<'a> {
    send: &'a SyncSender<Batch>,
    reusable_out: &'a Receiver<Vec<Output>>,
    reusable_text: &'a Receiver<Vec<u8>>,
    columns: usize,
    /// Batches sent and not yet taken up by the writer.
    waiting: &'a AtomicUsize,
}

impl ToWriter<'_> {
    fn fresh_out(&self) -> Vec<Output> {
        self.reusable_out
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(CHUNK_ROWS))
    }

    /// Hands `out` to the writer; formats it here first when the writer's queue is full.
    /// `false` when the writer has gone (it failed; the caller reports its error).
    ///
    /// Sends it as it is while the writer has fewer than [`WRITER_QUEUE`] batches waiting;
    /// otherwise (or when its channel is full) formats it here first: the writer is behind,
    /// and this thread would only wait for it later (at the end of the record, for all that is
    /// queued).
    fn send(&self, out: Vec<Output>) -> bool {
        let attempt = if self.waiting.load(Ordering::Acquire) < WRITER_QUEUE {
            self.waiting.fetch_add(1, Ordering::AcqRel);
            match self.send.try_send(Batch::Rows(out)) {
                Ok(()) => return true,
                Err(e) => {
                    self.waiting.fetch_sub(1, Ordering::AcqRel);
                    e
                }
            }
        } else {
            TrySendError::Full(Batch::Rows(out))
        };
        match attempt {
            TrySendError::Disconnected(_) => false,
            TrySendError::Full(Batch::Rows(out)) => {
                let mut text = self.reusable_text.try_recv().unwrap_or_default();
                text.clear();
                let rows = format_rows(&out, self.columns, &mut text);
                drop(out);
                self.send_counted(Batch::Text(text, rows))
            }
            TrySendError::Full(Batch::Text(..)) => unreachable!("only rows are offered"),
        }
    }

    /// Sends `batch`, waiting for room, counted as waiting until the writer takes it up.
    fn send_counted(&self, batch: Batch) -> bool {
        self.waiting.fetch_add(1, Ordering::AcqRel);
        self.send.send(batch).is_ok()
    }
}

/// Appends the rows of `out` (with `columns` diagnostic values) formatted to `text`; their
/// number.
fn format_rows(out: &[Output], columns: usize, text: &mut Vec<u8>) -> u64 {
    for o in out {
        format_motion_row(text, o.t, &o.motion, &o.diag[..columns]);
    }
    out.len() as u64
}

/// What the pipeline needs besides its ends: how to finish an estimate (extra diagnostic
/// columns) and how to word an estimator's failure at a line.
pub struct Stages<'a> {
    /// Number of diagnostic values written after the ten motion columns.
    pub columns: usize,
    /// Completes an estimate before it is written (e.g. the `crb_rate` column).
    pub complete: &'a (dyn Fn(&mut Output) + Sync),
    /// The CLI error of an estimator failure at a line of the data file (`None` at the end).
    pub failed: &'a (dyn Fn(ReconError, Option<u64>) -> CliError + Sync),
    /// The CLI error of a failed write of the output.
    pub write_failed: &'a (dyn Fn(std::io::Error) -> CliError + Sync),
}

/// Runs the pipeline over the whole of `reader`; returns the writer (for the caller to commit
/// its output) and the number of samples written.
///
/// # Errors
/// The first failure in file order: a row that cannot be read (exit 2), an estimator failure
/// (worded by `stages.failed`), or a failed write (exit 1).
pub fn run<R, E, W>(
    mut reader: DataReader<R>,
    driver: &mut Driver<E>,
    mut writer: MotionWriter<W>,
    stages: &Stages<'_>,
    mode: Mode,
    progress: &Progress,
) -> CliResult<(MotionWriter<W>, u64)>
where
    R: std::io::Read + Send,
    E: Estimator,
    W: Write + Send,
{
    let width = reader.width();
    let write_error = stages.write_failed;
    match mode {
        Mode::Inline => {
            let mut chunk = Chunk::new(width);
            let mut out = Vec::with_capacity(CHUNK_ROWS);
            let mut samples = 0;
            let mut read_before = 0;
            loop {
                let more = chunk.fill(&mut reader, width);
                let bytes = reader.bytes_read();
                progress.add_bytes(bytes - read_before);
                read_before = bytes;
                if !more {
                    break;
                }
                solve(&chunk, width, driver, stages, &mut out)?;
                samples +=
                    write_outputs(&mut writer, &mut out, stages.columns).map_err(write_error)?;
                progress.add_samples(chunk.t.len() as u64);
                if let Some(e) = chunk.error.take() {
                    return Err(e.into());
                }
            }
            // The estimates still held go straight to the file, chunk by chunk.
            let mut write_failure = None;
            let finished = driver.finish_into(&mut |chunk| {
                out.extend_from_slice(chunk);
                finish_outputs(&mut out, stages);
                match write_outputs(&mut writer, &mut out, stages.columns) {
                    Ok(n) => {
                        samples += n;
                        Ok(())
                    }
                    Err(e) => {
                        write_failure = Some(e);
                        Err(sink_stopped())
                    }
                }
            });
            if let Some(e) = write_failure {
                return Err(write_error(e));
            }
            finished.map_err(|e| (stages.failed)(e, None))?;
            Ok((writer, samples))
        }
        Mode::Threads => {
            let waiting = AtomicUsize::new(0);
            let waiting = &waiting;
            std::thread::scope(|s| {
                let (to_solver, from_reader) = sync_channel::<Chunk>(IN_FLIGHT);
                let (recycle_chunk, reusable_chunk) = channel::<Chunk>();
                let (to_writer, from_solver) = sync_channel::<Batch>(IN_FLIGHT);
                let (recycle_out, reusable_out) = channel::<Vec<Output>>();
                let (recycle_text, reusable_text) = channel::<Vec<u8>>();
                let reader_thread = s.spawn(move || {
                    read_stage(&mut reader, width, &to_solver, &reusable_chunk, progress)
                });
                let columns = stages.columns;
                let writer_thread = s.spawn(move || -> std::io::Result<(MotionWriter<W>, u64)> {
                    let mut samples = 0;
                    for batch in from_solver {
                        waiting.fetch_sub(1, Ordering::AcqRel);
                        // The solver may have stopped: a recycled buffer is then simply dropped.
                        match batch {
                            Batch::Rows(mut out) => {
                                samples += write_outputs(&mut writer, &mut out, columns)?;
                                let _ = recycle_out.send(out);
                            }
                            Batch::Text(text, rows) => {
                                writer.write_formatted(&text)?;
                                samples += rows;
                                let _ = recycle_text.send(text);
                            }
                        }
                    }
                    Ok((writer, samples))
                });
                let solved = solve_stage(
                    &from_reader,
                    &recycle_chunk,
                    &ToWriter {
                        send: &to_writer,
                        reusable_out: &reusable_out,
                        reusable_text: &reusable_text,
                        columns,
                        waiting,
                    },
                    width,
                    driver,
                    stages,
                    progress,
                );
                // Closing the channels ends the other two stages whatever happened here.
                drop(from_reader);
                drop(to_writer);
                let written = writer_thread
                    .join()
                    .expect("the writer thread does not panic");
                reader_thread
                    .join()
                    .expect("the reader thread does not panic");
                match (solved, written) {
                    (Err(e), _) => Err(e),
                    (Ok(()), Err(e)) => Err(write_error(e)),
                    (Ok(()), Ok(done)) => Ok(done),
                }
            })
        }
    }
}

/// The reader thread: chunks until the end or the first error (sent with its chunk).
fn read_stage<R: std::io::Read>(
    reader: &mut DataReader<R>,
    width: usize,
    to_solver: &SyncSender<Chunk>,
    reusable: &Receiver<Chunk>,
    progress: &Progress,
) {
    let mut read_before = 0;
    loop {
        let mut chunk = reusable.try_recv().unwrap_or_else(|_| Chunk::new(width));
        let more = chunk.fill(reader, width);
        let bytes = reader.bytes_read();
        progress.add_bytes(bytes - read_before);
        read_before = bytes;
        let last = chunk.error.is_some();
        if !more || to_solver.send(chunk).is_err() || last {
            return;
        }
    }
}

/// The solver stage of the threaded pipeline.
fn solve_stage<E: Estimator>(
    from_reader: &Receiver<Chunk>,
    recycle_chunk: &Sender<Chunk>,
    to_writer: &ToWriter<'_>,
    width: usize,
    driver: &mut Driver<E>,
    stages: &Stages<'_>,
    progress: &Progress,
) -> CliResult {
    for mut chunk in from_reader.iter() {
        let mut out = to_writer.fresh_out();
        solve(&chunk, width, driver, stages, &mut out)?;
        progress.add_samples(chunk.t.len() as u64);
        if !to_writer.send(out) {
            // The writer failed; its error is reported by the caller.
            return Ok(());
        }
        if let Some(e) = chunk.error.take() {
            return Err(e.into());
        }
        let _ = recycle_chunk.send(chunk);
    }
    // The estimates still held go to the writer chunk by chunk, in recycled buffers: the
    // memory in flight stays bounded however long the record (a smoother emits it all here).
    // (In batches of `FLUSH_ROWS`, however large the estimator's chunks: the finer the
    // batches, the more evenly the two threads share the formatting.)
    let mut writer_gone = false;
    let finished = driver.finish_into(&mut |chunk| {
        for piece in chunk.chunks(FLUSH_ROWS) {
            let mut out = to_writer.fresh_out();
            out.extend_from_slice(piece);
            finish_outputs(&mut out, stages);
            if !to_writer.send(out) {
                writer_gone = true;
                return Err(sink_stopped());
            }
        }
        Ok(())
    });
    if writer_gone {
        // The writer failed; its error is reported by the caller.
        return Ok(());
    }
    finished.map_err(|e| (stages.failed)(e, None))
}

/// What a sink returns to stop an estimator's flush when the output failed; the caller reports
/// the output's own error instead, so this text is never shown.
fn sink_stopped() -> ReconError {
    ReconError::Numerical {
        what: "writing the estimates".into(),
        reason: "the output failed".into(),
    }
}

/// Pushes every row of `chunk` through the driver; the estimates that became final are in
/// `out`, completed.
fn solve<E: Estimator>(
    chunk: &Chunk,
    width: usize,
    driver: &mut Driver<E>,
    stages: &Stages<'_>,
    out: &mut Vec<Output>,
) -> CliResult {
    let from = out.len();
    for ((&t, y), &line) in chunk
        .t
        .iter()
        .zip(chunk.y.chunks_exact(width))
        .zip(&chunk.lines)
    {
        driver
            .push(t, y, out)
            .map_err(|e| (stages.failed)(e, Some(line)))?;
    }
    for o in &mut out[from..] {
        (stages.complete)(o);
    }
    Ok(())
}

fn finish_outputs(out: &mut [Output], stages: &Stages<'_>) {
    for o in out {
        (stages.complete)(o);
    }
}

/// Writes and clears `out`; returns how many rows were written.
fn write_outputs<W: Write>(
    writer: &mut MotionWriter<W>,
    out: &mut Vec<Output>,
    columns: usize,
) -> std::io::Result<u64> {
    for o in out.iter() {
        writer.write(o.t, &o.motion, &o.diag[..columns])?;
    }
    let n = out.len() as u64;
    out.clear();
    Ok(n)
}
