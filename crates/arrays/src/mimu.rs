//! The MIMU4444BT packet stream: eight triaxial accelerometer + gyroscope IMUs on one board,
//! as recorded over Bluetooth (the format of the public recordings of
//! hcarlsso/Self-Calibration-Inertial-Sensor-Arrays-BCD.jl, MIT licence).
//!
//! # The stream
//! A 4-byte acknowledgement, then 106-byte packets:
//!
//! | bytes | content |
//! |---|---|
//! | 0 | `0xAA` |
//! | 2–3 | packet number |
//! | 4–7 | timestamp, big-endian `u32`, [`TICKS_PER_SECOND`] ticks per second |
//! | 8–103 | 8 IMUs × (ax ay az gx gy gz), big-endian `i16` counts |
//! | 104–105 | checksum: sum of bytes 0–103 mod 2¹⁶, big-endian |
//!
//! A packet that does not start with `0xAA` or whose checksum fails is not trusted: the decoder
//! resynchronises at the next `0xAA` and counts the bytes it passed over
//! ([`MimuRecording::skipped_bytes`], which also counts an incomplete packet at the end).
//! Timestamps are unwrapped over the `u32` overflow (the clock wraps every 67 s) and converted
//! to seconds from the first packet; a timestamp that does not increase (a step of zero, or a
//! step of more than 2³¹ ticks, which is a step backwards modulo 2³²) is an error naming the
//! byte offset and the packet.
//!
//! # Scales and axes
//! Accelerometers: [`ACCEL_SCALE`] = 9.80665/2048 m/s² per count (±16 g). Gyroscopes:
//! [`GYRO_SCALE`] = (1/16.4) °/s per count, converted to rad/s. The even-numbered IMUs (2, 4, 6,
//! 8) sit on the underside of the board: their accelerometer and gyroscope vectors are rotated
//! into the board frame by `v_board = C v_sensor` with [`EVEN_IMU_ROTATION`]
//! `C = [[0, −1, 0], [−1, 0, 0], [0, 0, −1]]`. Every vector this module returns is in the board
//! frame, so the uni-axial sensors of [`mimu_layout`] all point along the board axes.
//!
//! # Example
//! ```
//! // One packet: IMU 1 reads +1 g on its z axis, IMU 2 (underside) +1 g on its z axis,
//! // which is −1 g in the board frame.
//! let mut packet = vec![0u8; 106];
//! packet[0] = 0xAA;
//! packet[8 + 4..8 + 6].copy_from_slice(&2048i16.to_be_bytes());
//! packet[8 + 12 + 4..8 + 12 + 6].copy_from_slice(&2048i16.to_be_bytes());
//! let sum = packet[..104].iter().map(|&b| u32::from(b)).sum::<u32>() as u16;
//! packet[104..].copy_from_slice(&sum.to_be_bytes());
//! let mut stream = vec![0u8; 4]; // the acknowledgement
//! stream.extend_from_slice(&packet);
//!
//! let rec = arrays::mimu::parse_mimu4444bt(&stream, "one.bin").unwrap();
//! assert_eq!(rec.packets, 1);
//! assert!((rec.accel[0][2] - 9.80665).abs() < 1e-12); // IMU 1 z, board frame
//! assert!((rec.accel[0][5] + 9.80665).abs() < 1e-12); // IMU 2 z, board frame
//! ```

use std::io::Read;
use std::path::Path;

use kinematics::{Layout, Mat3, Sensor, Vec3};

use formats::{CsvTable, FormatError};

/// Bytes of the acknowledgement that opens a recording.
pub const ACK_BYTES: usize = 4;
/// Bytes of one packet.
pub const PACKET_BYTES: usize = 106;
/// The first byte of every packet.
pub const HEADER: u8 = 0xAA;
/// Number of IMUs on the board.
pub const IMUS: usize = 8;
/// Timestamp ticks per second (1 024 000 ticks per sample at 62.5 Hz).
pub const TICKS_PER_SECOND: f64 = 64.0e6;
/// m/s² per accelerometer count (±16 g range).
pub const ACCEL_SCALE: f64 = 9.80665 / 2048.0;
/// rad/s per gyroscope count ((1/16.4) °/s, ±2000 °/s range).
pub const GYRO_SCALE: f64 = std::f64::consts::PI / 180.0 / 16.4;
/// The largest gyroscope reading, rad/s (i16 full scale, ≈ 34.9 rad/s).
pub const GYRO_FULL_SCALE: f64 = 32767.0 * GYRO_SCALE;
/// `C` of `v_board = C v_sensor` for the even-numbered IMUs (2, 4, 6, 8), row-major.
pub const EVEN_IMU_ROTATION: [[f64; 3]; 3] = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];

/// A decoded recording, every vector in the board frame.
#[derive(Clone, Debug, PartialEq)]
pub struct MimuRecording {
    /// Time of each packet, s, from the first packet (unwrapped timestamps).
    pub t: Vec<f64>,
    /// Specific force, m/s²: IMU 1 x, y, z, IMU 2 x, y, z, … (board frame), per packet.
    pub accel: Vec<[f64; 24]>,
    /// Angular rate of each IMU's gyroscope, rad/s (board frame), per packet.
    pub gyro: Vec<[Vec3; IMUS]>,
    /// Bytes passed over: failed checksums, stray bytes, an incomplete packet at the end.
    pub skipped_bytes: usize,
    /// Number of valid packets (= `t.len()`).
    pub packets: usize,
}

impl MimuRecording {
    /// The mean of the eight gyroscopes at packet `i`, rad/s.
    ///
    /// # Panics
    /// If `i` is out of range.
    pub fn mean_gyro(&self, i: usize) -> Vec3 {
        self.gyro[i].iter().sum::<Vec3>() / IMUS as f64
    }

    /// Whether any gyroscope axis at packet `i` is within `fraction` of full scale
    /// ([`GYRO_FULL_SCALE`]), i.e. possibly saturated.
    ///
    /// # Panics
    /// If `i` is out of range.
    pub fn gyro_near_saturation(&self, i: usize, fraction: f64) -> bool {
        let limit = (1.0 - fraction) * GYRO_FULL_SCALE;
        self.gyro[i]
            .iter()
            .any(|g| g.iter().any(|v| v.abs() >= limit))
    }
}

/// Reads and decodes a MIMU4444BT recording (see the module doc).
pub fn read_mimu4444bt(path: impl AsRef<Path>) -> Result<MimuRecording, FormatError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| FormatError::Open {
        path: path.display().to_string(),
        source,
    })?;
    parse_mimu4444bt(&bytes, &path.display().to_string())
}

fn even_rotation() -> Mat3 {
    let c = EVEN_IMU_ROTATION;
    Mat3::new(
        c[0][0], c[0][1], c[0][2], c[1][0], c[1][1], c[1][2], c[2][0], c[2][1], c[2][2],
    )
}

fn checksum_ok(p: &[u8]) -> bool {
    let sum = p[..104].iter().map(|&b| u32::from(b)).sum::<u32>() & 0xFFFF;
    sum == u32::from(u16::from_be_bytes([p[104], p[105]]))
}

/// Decodes a MIMU4444BT byte stream; `name` (the file) is used in errors.
pub fn parse_mimu4444bt(bytes: &[u8], name: &str) -> Result<MimuRecording, FormatError> {
    let err = |message: String| FormatError::File {
        path: name.to_owned(),
        message,
    };
    if bytes.len() < ACK_BYTES {
        return Err(err(format!(
            "{} bytes is shorter than the {ACK_BYTES}-byte acknowledgement",
            bytes.len()
        )));
    }
    let c = even_rotation();
    let mut rec = MimuRecording {
        t: Vec::new(),
        accel: Vec::new(),
        gyro: Vec::new(),
        skipped_bytes: 0,
        packets: 0,
    };
    let mut pos = ACK_BYTES;
    // Unwrapped tick count of the last packet relative to the first, and its raw value.
    let mut last: Option<(u32, u64)> = None;
    while pos + PACKET_BYTES <= bytes.len() {
        let p = &bytes[pos..pos + PACKET_BYTES];
        if p[0] != HEADER || !checksum_ok(p) {
            // Resynchronise at the next header byte.
            let next = bytes[pos + 1..]
                .iter()
                .position(|&b| b == HEADER)
                .map_or(bytes.len(), |k| pos + 1 + k);
            rec.skipped_bytes += next - pos;
            pos = next;
            continue;
        }
        let raw = u32::from_be_bytes([p[4], p[5], p[6], p[7]]);
        let ticks = match last {
            None => 0,
            Some((prev, prev_ticks)) => {
                let step = raw.wrapping_sub(prev);
                if step == 0 || step > 1 << 31 {
                    return Err(err(format!(
                        "byte {pos} (packet {}): the timestamp {raw} does not increase after \
                         {prev}",
                        rec.packets + 1
                    )));
                }
                prev_ticks + u64::from(step)
            }
        };
        last = Some((raw, ticks));
        let count = |k: usize| f64::from(i16::from_be_bytes([p[8 + 2 * k], p[9 + 2 * k]]));
        let mut accel = [0.0; 24];
        let mut gyro = [Vec3::zeros(); IMUS];
        for imu in 0..IMUS {
            let base = 6 * imu;
            let a = Vec3::new(count(base), count(base + 1), count(base + 2)) * ACCEL_SCALE;
            let g = Vec3::new(count(base + 3), count(base + 4), count(base + 5)) * GYRO_SCALE;
            // IMU numbers are 1-based: index 1, 3, 5, 7 are IMUs 2, 4, 6, 8.
            let (a, g) = if imu % 2 == 1 { (c * a, c * g) } else { (a, g) };
            accel[3 * imu..3 * imu + 3].copy_from_slice(a.as_slice());
            gyro[imu] = g;
        }
        rec.t.push(ticks as f64 / TICKS_PER_SECOND);
        rec.accel.push(accel);
        rec.gyro.push(gyro);
        rec.packets += 1;
        pos += PACKET_BYTES;
    }
    rec.skipped_bytes += bytes.len() - pos;
    if rec.packets == 0 {
        return Err(err(format!(
            "no valid {PACKET_BYTES}-byte packet (header 0x{HEADER:02X}, checksum) in {} bytes",
            bytes.len()
        )));
    }
    Ok(rec)
}

/// The names of the 24 uni-axial sensors, `imu1_x` … `imu8_z`, in the order of
/// [`MimuRecording::accel`].
pub fn sensor_names() -> Vec<String> {
    (1..=IMUS)
        .flat_map(|k| ["x", "y", "z"].map(move |a| format!("imu{k}_{a}")))
        .collect()
}

/// Nominal IMU positions (m), `IMU_positions.csv` of the source repository: x, y = ±9.45 mm,
/// z = ±1 mm (the even IMUs on the underside).
pub const NOMINAL_POSITIONS: [[f64; 3]; IMUS] = [
    [-0.00945, 0.00945, 0.001],
    [-0.00945, 0.00945, -0.001],
    [-0.00945, -0.00945, 0.001],
    [-0.00945, -0.00945, -0.001],
    [0.00945, 0.00945, 0.001],
    [0.00945, 0.00945, -0.001],
    [0.00945, -0.00945, 0.001],
    [0.00945, -0.00945, -0.001],
];

/// The nominal layout of the 24 accelerometer axes ([`NOMINAL_POSITIONS`], board axes), in
/// the order of [`MimuRecording::accel`].
pub fn nominal_layout() -> Layout {
    let names = sensor_names();
    let sensors = (0..3 * IMUS)
        .map(|j| {
            let p = NOMINAL_POSITIONS[j / 3];
            Sensor::new(
                names[j].clone(),
                Vec3::new(p[0], p[1], p[2]),
                Vec3::ith(j % 3, 1.0),
            )
            .expect("finite constants")
        })
        .collect();
    Layout::new(sensors).expect("distinct names")
}

/// The nominal layout of the board's 24 accelerometer axes from `IMU_positions.csv`: sensor
/// `imuK_A` sits at the position of IMU K and points along the board axis A, matching the
/// board-frame columns of [`MimuRecording::accel`].
///
/// The file has a header `axes, IMU 1, …, IMU 8` and the rows `x`, `y`, `z` (m), in any order.
/// It is read as every gyrofree table ([`formats::CsvTable`]: quoted cells, a byte-order mark,
/// `#` comments and blank lines; a duplicate column, a separator at the end of the lines or a
/// row of another width refused, in the words of the other readers, naming the line and
/// column). The first column holds each row's axis, whatever its name; the columns `IMU 1` …
/// `IMU 8` are found by name, in any order, and further columns are ignored.
pub fn mimu_layout(positions_csv: &Path) -> Result<Layout, FormatError> {
    read_positions(CsvTable::open(positions_csv)?)
}

/// [`mimu_layout`] from the text of the positions file; `name` is used in errors.
pub fn parse_mimu_positions(text: &str, name: &str) -> Result<Layout, FormatError> {
    read_positions(CsvTable::new(text.as_bytes(), name)?)
}

/// The layout of [`mimu_layout`] from the positions table, its header read.
fn read_positions<R: Read>(mut table: CsvTable<R>) -> Result<Layout, FormatError> {
    let what = "positions file (axes, IMU 1, …, IMU 8)";
    let cols: Vec<usize> = (1..=IMUS)
        .map(|k| table.require(&format!("IMU {k}"), what, Some("metres")))
        .collect::<Result<_, _>>()?;
    if let Some(k) = cols.iter().position(|&c| c == 0) {
        return Err(table.file_error(format!(
            "the first column holds the axes (x, y, z), found 'IMU {}'",
            k + 1
        )));
    }
    let mut pos: [[Option<f64>; 3]; IMUS] = [[None; 3]; IMUS];
    while table.next_row()? {
        let axis = match table.text(0)? {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            other => {
                return Err(table.cell_error(
                    0,
                    format!("'{}' is not an axis (x, y or z)", formats::excerpt(other)),
                ));
            }
        };
        for (imu, &c) in cols.iter().enumerate() {
            let v = table.number(c)?;
            if pos[imu][axis].replace(v).is_some() {
                return Err(table.cell_error(
                    0,
                    format!("the axis '{}' is given twice", ["x", "y", "z"][axis]),
                ));
            }
        }
    }
    let mut sensors = Vec::with_capacity(3 * IMUS);
    let names = sensor_names();
    for (imu, p) in pos.iter().enumerate() {
        let mut r = Vec3::zeros();
        for (axis, v) in p.iter().enumerate() {
            r[axis] = v.ok_or_else(|| {
                table.file_error(format!("the row '{}' is missing", ["x", "y", "z"][axis]))
            })?;
        }
        for axis in 0..3 {
            let s = Sensor::new(names[3 * imu + axis].clone(), r, Vec3::ith(axis, 1.0))
                .map_err(|e| table.file_error(e.to_string()))?;
            sensors.push(s);
        }
    }
    Layout::new(sensors).map_err(|e| table.file_error(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One packet with the given timestamp and raw counts (IMU-major, ax ay az gx gy gz).
    fn packet(timestamp: u32, counts: &[i16; 48]) -> Vec<u8> {
        let mut p = vec![0u8; PACKET_BYTES];
        p[0] = HEADER;
        p[2..4].copy_from_slice(&7u16.to_be_bytes());
        p[4..8].copy_from_slice(&timestamp.to_be_bytes());
        for (k, c) in counts.iter().enumerate() {
            p[8 + 2 * k..10 + 2 * k].copy_from_slice(&c.to_be_bytes());
        }
        let sum = p[..104].iter().map(|&b| u32::from(b)).sum::<u32>() as u16;
        p[104..].copy_from_slice(&sum.to_be_bytes());
        p
    }

    fn stream(packets: &[Vec<u8>]) -> Vec<u8> {
        let mut s = vec![0xA0, 0x28, 0x00, 0xC8];
        for p in packets {
            s.extend_from_slice(p);
        }
        s
    }

    fn counts(seed: i16) -> [i16; 48] {
        std::array::from_fn(|k| (k as i16 - 24) * 97 + seed)
    }

    #[test]
    fn scales_and_rotation_of_the_even_imus() {
        let c = counts(3);
        let rec = parse_mimu4444bt(&stream(&[packet(100, &c)]), "s.bin").unwrap();
        assert_eq!(rec.packets, 1);
        assert_eq!(rec.skipped_bytes, 0);
        assert_eq!(rec.t, vec![0.0]);
        for imu in 0..IMUS {
            let raw = |k: usize| f64::from(c[6 * imu + k]);
            let a = [raw(0), raw(1), raw(2)].map(|v| v * 9.80665 / 2048.0);
            // (1/16.4) °/s per count, in rad/s.
            let g = [raw(3), raw(4), raw(5)].map(|v| v / 16.4 * std::f64::consts::PI / 180.0);
            // Odd IMUs: as read. Even IMUs: board = (−y, −x, −z) of the sensor.
            let (ab, gb) = if imu % 2 == 0 {
                (a, g)
            } else {
                ([-a[1], -a[0], -a[2]], [-g[1], -g[0], -g[2]])
            };
            for k in 0..3 {
                assert!((rec.accel[0][3 * imu + k] - ab[k]).abs() < 1e-12);
                assert!((rec.gyro[0][imu][k] - gb[k]).abs() < 1e-12);
            }
        }
        // Full scale: 16 g and 2000 °/s.
        let mut big = [0i16; 48];
        big[0] = i16::MAX;
        big[3] = i16::MIN;
        let rec = parse_mimu4444bt(&stream(&[packet(0, &big)]), "s.bin").unwrap();
        assert!((rec.accel[0][0] / 9.80665 - 16.0).abs() < 1e-3);
        assert!((rec.gyro[0][0].x.to_degrees() + 32768.0 / 16.4).abs() < 1e-9);
        assert!(rec.gyro_near_saturation(0, 0.02));
        assert!(
            !parse_mimu4444bt(&stream(&[packet(0, &counts(0))]), "s.bin")
                .unwrap()
                .gyro_near_saturation(0, 0.02)
        );
    }

    #[test]
    fn a_failed_checksum_is_skipped_and_the_stream_resynchronised() {
        let good1 = packet(1_000, &counts(1));
        let mut bad = packet(1_024_000 + 1_000, &counts(2));
        bad[50] ^= 0x01; // a flipped bit: the checksum fails
        let good2 = packet(2 * 1_024_000 + 1_000, &counts(3));
        let mut s = stream(std::slice::from_ref(&good1));
        s.extend_from_slice(&[0x12, 0xAA, 0x34]); // stray bytes, one of them a false header
        s.extend_from_slice(&bad);
        s.extend_from_slice(&good2);
        s.extend_from_slice(&good1[..50]); // an incomplete packet at the end
        let rec = parse_mimu4444bt(&s, "s.bin").unwrap();
        assert_eq!(rec.packets, 2);
        assert_eq!(rec.skipped_bytes, 3 + PACKET_BYTES + 50);
        assert_eq!(rec.t, vec![0.0, 2.0 / 62.5]);
        let ok = parse_mimu4444bt(&stream(&[good1, good2]), "s.bin").unwrap();
        assert_eq!(ok.accel, rec.accel);
        assert_eq!(ok.gyro, rec.gyro);
    }

    #[test]
    fn timestamps_unwrap_over_the_u32_overflow() {
        let step = 1_024_000u32;
        let start = u32::MAX - step - 5;
        let ts: Vec<u32> = (0..4).map(|k| start.wrapping_add(k * step)).collect();
        assert!(ts[2] < ts[1], "the test must cross the wrap");
        let ps: Vec<_> = ts.iter().map(|&t| packet(t, &counts(0))).collect();
        let rec = parse_mimu4444bt(&stream(&ps), "s.bin").unwrap();
        for (k, t) in rec.t.iter().enumerate() {
            assert!((t - k as f64 / 62.5).abs() < 1e-12, "{t}");
        }
    }

    #[test]
    fn a_timestamp_that_does_not_increase_is_an_error_naming_the_place() {
        let ps = [packet(5_000_000, &counts(0)), packet(4_000_000, &counts(0))];
        let e = parse_mimu4444bt(&stream(&ps), "back.bin")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("back.bin: byte 110 (packet 2)"), "{e}");
        let ps = [packet(5, &counts(0)), packet(5, &counts(0))];
        assert!(parse_mimu4444bt(&stream(&ps), "same.bin").is_err());
    }

    #[test]
    fn garbage_and_truncated_input_are_errors_not_panics() {
        for bytes in [
            vec![],
            vec![1, 2],
            vec![0xAA; 3],
            vec![0xAA; 4 + 105],
            vec![0xAA; 1000],
            (0..5000u32).map(|k| (k * 37 % 251) as u8).collect(),
        ] {
            let e = parse_mimu4444bt(&bytes, "junk.bin")
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("junk.bin: "), "{e}");
        }
        let p = packet(0, &counts(0));
        for cut in 0..PACKET_BYTES {
            let mut s = stream(std::slice::from_ref(&p));
            s.truncate(ACK_BYTES + cut);
            assert!(parse_mimu4444bt(&s, "cut.bin").is_err());
        }
    }

    #[test]
    fn the_layout_from_the_positions_file() {
        let csv = "axes, IMU 1, IMU 2, IMU 3, IMU 4, IMU 5, IMU 6, IMU 7, IMU 8\n\
                   x, -0.00945,  -0.00945,  -0.00945,  -0.00945,  0.00945,   0.00945,   0.00945,   0.00945\n\
                   y,  0.00945,   0.00945,  -0.00945,  -0.00945,  0.00945,   0.00945,  -0.00945,  -0.00945\n\
                   z,  0.001,    -0.001,     0.001,    -0.001,    0.001,    -0.001,     0.001,    -0.001\n";
        let layout = parse_mimu_positions(csv, "p.csv").unwrap();
        assert_eq!(layout, nominal_layout());
        assert_eq!(layout.len(), 24);
        let s = &layout.sensors()[4]; // imu2_y
        assert_eq!(s.name(), "imu2_y");
        assert_eq!(s.position(), Vec3::new(-0.00945, 0.00945, -0.001));
        assert_eq!(s.direction(), Vec3::y());
        assert_eq!(layout.sensors()[23].name(), "imu8_z");

        let e = parse_mimu_positions(
            &csv.replace("0.001,    -0.001,     0.001", "0.001, q, 0"),
            "p.csv",
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("p.csv, line 4, column 'IMU 2'"), "{e}");
        let no_z: String = csv.lines().take(3).map(|l| format!("{l}\n")).collect();
        let e = parse_mimu_positions(&no_z, "p.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("'z' is missing"), "{e}");
        assert!(parse_mimu_positions("", "p.csv").is_err());
        assert!(parse_mimu_positions("axes, IMU 1\n", "p.csv").is_err());
    }

    /// The positions file of an exporter of its own: read as the clean file, or refused in the
    /// words of the other gyrofree tables, naming the file (and the line and column).
    #[test]
    fn positions_files_read_as_the_clean_one_or_are_refused() {
        let clean = "axes,IMU 1,IMU 2,IMU 3,IMU 4,IMU 5,IMU 6,IMU 7,IMU 8\n\
                     x,-0.00945,-0.00945,-0.00945,-0.00945,0.00945,0.00945,0.00945,0.00945\n\
                     y,0.00945,0.00945,-0.00945,-0.00945,0.00945,0.00945,-0.00945,-0.00945\n\
                     z,0.001,-0.001,0.001,-0.001,0.001,-0.001,0.001,-0.001\n";
        assert_eq!(
            parse_mimu_positions(clean, "p.csv").unwrap(),
            nominal_layout()
        );
        let per_line = |f: &dyn Fn(usize, &str) -> String| -> String {
            clean
                .lines()
                .enumerate()
                .map(|(i, l)| f(i, l) + "\n")
                .collect()
        };
        let quoted = per_line(&|_, l| {
            l.split(',')
                .map(|c| format!("\"{c}\""))
                .collect::<Vec<_>>()
                .join(",")
        });
        // IMU 8's column first, IMU 1's last: found by name.
        let reordered = per_line(&|_, l| {
            let mut c: Vec<&str> = l.split(',').collect();
            c[1..].reverse();
            c.join(",")
        });
        let read_as_clean = [
            ("a byte-order mark", format!("\u{feff}{clean}")),
            ("quoted cells", quoted),
            ("CRLF, comments, blank lines", {
                let crlf = clean.replace('\n', "\r\n");
                format!("# IMU_positions.csv\r\n\r\n{crlf}\r\n")
            }),
            ("spaces around cells", clean.replace(',', " , ")),
            ("rows in another order", {
                let l: Vec<&str> = clean.lines().collect();
                format!("{}\n{}\n{}\n{}\n", l[0], l[3], l[1], l[2])
            }),
            ("columns in another order", reordered),
            (
                "an extra column",
                per_line(&|i, l| format!("{l},{}", if i == 0 { "note" } else { "0" })),
            ),
        ];
        for (what, text) in read_as_clean {
            assert_eq!(
                parse_mimu_positions(&text, "p.csv").map_err(|e| e.to_string()),
                Ok(nominal_layout()),
                "{what}"
            );
        }
        let refused = [
            (
                "a separator at the end of every line",
                per_line(&|_, l| format!("{l},")),
                "p.csv, line 1: header column 10 has no name (a separator at the end of the line?)",
            ),
            (
                "a separator at the end of a row",
                clean.replacen("-0.001\n", "-0.001,\n", 1),
                "p.csv, line 4: ",
            ),
            (
                "a missing column",
                per_line(&|_, l| {
                    let c: Vec<&str> = l.split(',').collect();
                    c[..8].join(",")
                }),
                "p.csv: the positions file (axes, IMU 1, …, IMU 8) has no column 'IMU 8'",
            ),
            (
                "a column with its unit",
                clean.replacen("IMU 3", "IMU 3 (mm)", 1),
                "column 'IMU 3 (mm)' looks like it: name the column exactly 'IMU 3', with the \
                 values in metres",
            ),
            (
                "a duplicate column",
                clean.replacen("IMU 5", "IMU 4", 1),
                "p.csv, line 1: the header names column 'IMU 4' twice (columns 5 and 6)",
            ),
            (
                "NaN",
                clean.replacen("0.001,", "NaN,", 1),
                "p.csv, line 4, column 'IMU 1': 'NaN' is not a finite number",
            ),
            (
                "inf",
                clean.replacen("-0.001\n", "inf\n", 1),
                "p.csv, line 4, column 'IMU 8': 'inf' is not a finite number",
            ),
            (
                "an empty cell",
                clean.replacen("0.001,", ",", 1),
                "p.csv, line 4, column 'IMU 1': ",
            ),
            (
                "a decimal comma in quotes",
                clean.replacen("0.001,", "\"0,001\",", 1),
                "p.csv, line 4, column 'IMU 1': '0,001' is not a number",
            ),
            (
                "an axis twice",
                clean.replacen("y,", "x,", 1),
                "p.csv, line 3, column 'axes': the axis 'x' is given twice",
            ),
            (
                "an axis in capitals",
                clean.replacen("z,", "Z,", 1),
                "p.csv, line 4, column 'axes': 'Z' is not an axis (x, y or z)",
            ),
            (
                "no axis column",
                per_line(&|_, l| l.split_once(',').unwrap().1.to_owned()),
                "p.csv: the first column holds the axes (x, y, z), found 'IMU 1'",
            ),
            (
                "';' separators",
                clean.replace(',', ";"),
                "p.csv, line 1: the header 'axes;IMU 1;",
            ),
            (
                "a header only",
                clean.lines().next().unwrap().to_owned() + "\n",
                "p.csv: the row 'x' is missing",
            ),
            ("an empty file", String::new(), "p.csv"),
        ];
        for (what, text, needle) in refused {
            let e = parse_mimu_positions(&text, "p.csv")
                .map(|_| ())
                .unwrap_err();
            let e = e.to_string();
            assert!(
                e.starts_with("p.csv") && e.contains(needle) && !e.contains('\n'),
                "{what}: {e}"
            );
        }
        // Extreme but finite positions are read as given.
        let far = clean.replacen("0.001,", "1e308,", 1);
        let layout = parse_mimu_positions(&far, "p.csv").unwrap();
        assert_eq!(layout.sensors()[0].position().z, 1e308);
    }
}
