//! The files of gyrofree: layout, sensor-data and motion CSV, and the motion-profile TOML.
//!
//! The contract is `docs/cli.md` and `docs/formats.md`. Every CSV file has one header line, may have `#`
//! comment lines, and is matched by column *name*, never by position. Every error names the
//! file, the line (1-based, as an editor shows it) and, where one is at fault, the column:
//!
//! ```text
//! layout.csv, line 4, column 'dx': the direction (0, 0, 0) has zero length
//! ```
//!
//! | file | columns |
//! |---|---|
//! | layout | `name,x,y,z,dx,dy,dz` and optional `bias` (m/s²), `scale` (1 = ideal), `noise` (1-σ, m/s²) |
//! | sensor data | `t` and one column per layout name, any order; `t` strictly increasing |
//! | motion | `t` and [`MOTION_COLUMNS`]; further (diagnostic) columns are allowed |
//!
//! A file from another exporter is never guessed at: a `;` or tab separator, a decimal comma,
//! a separator at the end of each line or a unit in a column's name (`t (s)`) is refused with
//! the reason ([`foreign_separator`] and [`similar_column`] find them for the message).
//!
//! Other crates read their own small tables (a reference rate, a column map) through
//! [`CsvTable`], the same reader with the same rules and messages.
//!
//! Readers of data and motion stream one row at a time ([`DataReader`], [`MotionReader`]), so a
//! file of any length is read in constant memory; [`read_data`] and [`read_motion`] collect.
//! Numbers are written in the shortest form that reads back to the same `f64` ([`fmt_f64`]),
//! and read correctly rounded with the grammar of `str::parse::<f64>` ([`parse_f64`]): a plain
//! decimal `w·10^-f` of at most 19 digits is rounded once, by Clinger's exact quotient
//! `w / 10^f` when `w < 2^53` and `f ≤ 22` (both operands exact in `f64`, so the division's
//! one rounding is the only one), otherwise by Eisel–Lemire (the top bits of `w` times a
//! 128-bit significand of `5^-f` decide the rounding; for `f ≤ 27` that product is always
//! close enough); every other text by `fast-float2`.
//!
//! The profile TOML ([`parse_profile`]) describes a motion for `gyrofree simulate --profile`:
//!
//! ```toml
//! samples = 2000          # optional, default 100
//! dt = 0.001              # s, optional, default 1
//! initial_rate = [0.0, 0.0, 1.0]   # rad/s, optional, default 0
//! integrator = "cubic"    # "trapezoid" (default), "cubic" or "exact"
//!
//! # Either the paper's 6×8 array (rows σ_L x,y,z, Ω̇ x,y,z; columns a d s a1 f1 a2 f2 ns) …
//! # coefficients = [[1, 3, 0, 0.5, 0.03, 0.1, 0.02, 0], …]
//! # … or one table per component; a component not named is zero.
//! [accel_x]
//! kind = "sines"
//! terms = [{ amplitude = 2.0, frequency = 1.5 }, { amplitude = 0.5, frequency = 7.0, phase = 1.0 }]
//! [ang_accel_z]
//! kind = "steps"
//! initial = 0.0
//! steps = [{ t = 0.5, value = 10.0 }, { t = 1.0, value = 0.0 }]
//! [ang_accel_y]
//! kind = "constant"
//! value = 0.3
//! ```
//!
//! Component kinds: `zero`, `constant {value}`, `sines {terms}`, `steps {initial, steps}`,
//! `paper {coefficients = [a, d, s, a1, f1, a2, f2, ns]}`.
//!
//! # Example
//! ```
//! let csv = "# a two-sensor layout\nname,x,y,z,dx,dy,dz\na1,0.3,0,0,0,1,0\na2,0,0.3,0,0,0,2\n";
//! let table = formats::parse_layout(csv.as_bytes(), "inline.csv").unwrap();
//! assert_eq!(table.layout.len(), 2);
//! assert_eq!(table.layout.sensors()[1].direction().z, 1.0); // normalised on reading
//!
//! let bad = "name,x,y,z,dx,dy,dz\na1,0,0,0,0,0,0\n";
//! let e = formats::parse_layout(bad.as_bytes(), "bad.csv").unwrap_err();
//! assert!(e.to_string().starts_with("bad.csv, line 2"));
//! ```

mod csv;
mod data;
mod error;
mod layout;
mod motion;
mod number;
mod profile;
mod table;

pub use csv::CsvTable;
pub use data::{Data, DataMatch, DataReader, DataWriter, read_data};
pub use error::FormatError;
pub use layout::{LayoutTable, parse_layout, read_layout, write_layout, write_layout_table};
pub use motion::{
    MOTION_COLUMNS, MotionReader, MotionTable, MotionWriter, format_motion_row, read_motion,
};
pub use number::{fmt_f64, parse_f64, write_f64};
pub use profile::{MAX_PROFILE, ProfileFile, ProfileGiven, parse_profile, read_profile};
pub use table::{
    MAX_FIELDS, MAX_LINE, excerpt, foreign_header, foreign_row_hint, foreign_separator,
    similar_column,
};
