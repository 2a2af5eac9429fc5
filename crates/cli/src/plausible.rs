//! Warnings about files that read without error but look like another unit than gyrofree's:
//! times in milliseconds, positions in millimetres. Neither can be told for certain from the
//! file (the paper's examples are sampled 1 s apart; a vehicle-wide array spans metres), so
//! the run goes on and says what it read. Commands read their layout through [`read_layout`]
//! (or, with its units and clocks, [`read_array_layout`]), a motion file of their own through
//! [`read_motion`] and a whole data file through [`read_data`], which warn as they read.

use std::path::Path;

use kinematics::Layout;

use crate::error::CliResult;

/// [`formats::read_layout`], warning about positions that look like millimetres.
pub fn read_layout(path: &Path) -> CliResult<formats::LayoutTable> {
    let table = formats::read_layout(path)?;
    warn_far_positions(&path.display().to_string(), &table.layout);
    Ok(table)
}

/// [`arrays::layout::read_array_layout`] (a layout with units and clocks), warning about
/// positions that look like millimetres as [`read_layout`] does.
pub fn read_array_layout(path: &Path) -> CliResult<arrays::layout::ArrayLayout> {
    let layout = arrays::layout::read_array_layout(path)?;
    warn_far_positions(&path.display().to_string(), &layout.layout);
    Ok(layout)
}

/// [`formats::read_motion`], warning about times that look like milliseconds.
pub fn read_motion(path: &Path) -> CliResult<formats::MotionTable> {
    let m = formats::read_motion(path)?;
    warn_first_interval(path, &m.t);
    Ok(m)
}

/// [`formats::read_data`] (a whole sensor-data file), warning about times that look like
/// milliseconds.
pub fn read_data(path: &Path, layout: &Layout, m: formats::DataMatch) -> CliResult<formats::Data> {
    let d = formats::read_data(path, layout, m)?;
    warn_first_interval(path, &d.t);
    Ok(d)
}

/// [`warn_slow_times`] on the interval between the first two of the times `t` of `path`.
fn warn_first_interval(path: &Path, t: &[f64]) {
    if let [t0, t1, ..] = t[..] {
        warn_slow_times(&path.display().to_string(), t1 - t0);
    }
}

/// A sample interval (s) from which a data file's times are questioned: 0.1 s is 10 Hz, far
/// below any accelerometer array's rate for rates of turn (the paper's examples at 1 s are slow
/// on purpose and get the warning too), and what times in milliseconds at 10 kHz or slower
/// read as seconds look like.
pub const SLOW_INTERVAL: f64 = 0.1;

/// Warns on stderr when `dt`, the interval between the first two samples of the file shown as
/// `shown`, is [`SLOW_INTERVAL`] or more: times in milliseconds read as seconds.
pub fn warn_slow_times(shown: &str, dt: f64) {
    if dt >= SLOW_INTERVAL {
        eprintln!(
            "gyrofree: warning: {shown}: the first two samples are {} s apart: t is read in \
             seconds (if the logger wrote milliseconds, divide t by 1000)",
            formats::fmt_f64(dt)
        );
    }
}

/// A coordinate (m) from which a layout's positions are questioned: 5 m is beyond any array
/// on a head, a dummy or a car (a car is about 4.5 m long), and what a 5 mm arm written in
/// millimetres reads as. (It was 10 m, which let the MIMU4444BT board, ±9.45 mm, through.)
pub const FAR_POSITION: f64 = 5.0;

/// Warns on stderr when a sensor of `layout` (read from the file shown as `shown`)
/// has a coordinate of [`FAR_POSITION`] or more in magnitude (the largest, which cannot
/// overflow as a length could): positions in millimetres read as metres.
fn warn_far_positions(shown: &str, layout: &Layout) {
    let far = layout
        .sensors()
        .iter()
        .map(|s| (s.name(), s.position().amax()))
        .reduce(|best, next| if next.1 > best.1 { next } else { best });
    if let Some((name, r)) = far
        && r >= FAR_POSITION
    {
        eprintln!(
            "gyrofree: warning: {shown}: sensor '{name}' has a coordinate of {} m: positions \
             are read in metres (if they are millimetres, divide x, y and z by 1000)",
            formats::fmt_f64(r)
        );
    }
}
