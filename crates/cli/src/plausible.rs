//! Warnings about files that read without error but look like another unit than gyrofree's:
//! times in milliseconds, positions in millimetres. Neither can be told for certain from the
//! file (the paper's examples are sampled 1 s apart; a vehicle-wide array spans metres), so
//! the run goes on and says what it read.

use kinematics::Layout;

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

/// A coordinate (m) from which a layout's positions are questioned: 10 m
/// is beyond any array on a head, a dummy or a vehicle, and what a 10 mm arm written in
/// millimetres reads as.
pub const FAR_POSITION: f64 = 10.0;

/// Warns on stderr when a sensor of `layout` (read from the file shown as `shown`)
/// has a coordinate of [`FAR_POSITION`] or more in magnitude (the largest, which cannot
/// overflow as a length could): positions in millimetres read as metres.
pub fn warn_far_positions(shown: &str, layout: &Layout) {
    let far = layout
        .sensors()
        .iter()
        .map(|s| (s.name(), s.position().amax()))
        .fold(None, |best: Option<(&str, f64)>, (n, r)| match best {
            Some((_, b)) if b >= r => best,
            _ => Some((n, r)),
        });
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
