//! ISO/TS 13499 (ISO-MME) test folders: writing the channels of a motion, reading channels of
//! files written by any tool.
//!
//! A test `T` is a folder with `T.mme` (test header), `Channel/T.chn` (the list of channels,
//! `Name of channel NNN :CODE / name`) and one `Channel/T.NNN` per channel: header lines
//! `Key :Value` (the key padded to 28 characters, as common tools write it), then one sample
//! per line. The 16-character channel code is test object, position, main location (4),
//! fine locations 1–3 (2 each), physical dimension (2: `AC` acceleration m/(s·s), `AV` angular
//! velocity rad/s, `AA` angular acceleration rad/(s·s)), direction (`X`, `Y`, `Z`) and filter
//! class (`A` CFC 1000, `B` 600, `C` 180, `D` 60, `0` unfiltered), e.g. `11HEAD000000ACXA`.
//!
//! **Reading real files** ([`read_folder`], [`parse_channel`]): text is decoded as UTF-8 (a BOM
//! is dropped) and, when it is not valid UTF-8, as Windows-1252 (a superset of the printable
//! ISO-8859-1); a header line is split at its **first** colon only, so values may contain `:`
//! (times, paths); `NOVALUE` (any case) or an empty value means absent; keys are matched
//! without regard to case or padding; CRLF line ends are accepted; file names are matched
//! case-insensitively (`T.MME`, `CHANNEL/T.CHN`). The time axis is implicit: `Time of first
//! sample` (0 when absent) and `Sampling interval` (required); a `Number of samples` that
//! disagrees with the data is an error, as is a sample that is not a number. A `NOVALUE`
//! sample is kept as `None`; callers that need every value say which sample is missing.

use std::path::{Path, PathBuf};

use crate::cfc::letter_of;
use crate::criteria::Channels;
use crate::error::ImpactError;

/// Width of the key column of written header lines.
pub const KEY_WIDTH: usize = 28;

/// The text written for an absent value.
pub const NOVALUE: &str = "NOVALUE";

/// One channel to write.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelOut {
    /// 16-character channel code.
    pub code: String,
    /// Human-readable name (`Name of the channel`).
    pub name: String,
    /// Unit, as ISO-MME writes it (`m/(s*s)`, `rad/s`, `rad/(s*s)`).
    pub unit: String,
    /// Channel frequency class, `None` when unfiltered.
    pub cfc: Option<f64>,
    /// Sampling interval, s.
    pub dt: f64,
    /// Time of the first sample, s.
    pub t0: f64,
    /// The samples.
    pub values: Vec<f64>,
}

/// Formats a number in the shortest text that reads back to the same `f64`.
pub fn fmt_number(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || (1e-4..1e15).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// Checks a channel code: 16 characters, ASCII letters and digits.
pub fn check_code(code: &str) -> Result<(), ImpactError> {
    if code.len() != 16 || !code.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return Err(ImpactError::bad(
            "channel code",
            code,
            "an ISO-MME channel code has 16 letters or digits",
        ));
    }
    Ok(())
}

/// The channel code `prefix` (12 characters: test object, position, main location, fine
/// locations 1–3) + physical dimension + direction + filter letter.
pub fn channel_code(
    prefix: &str,
    dimension: &str,
    direction: char,
    filter: char,
) -> Result<String, ImpactError> {
    if prefix.len() != 12 || !prefix.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return Err(ImpactError::bad(
            "channel-code prefix",
            prefix,
            "must be 12 ASCII letters or digits (test object, position, main location, fine \
             locations 1–3), e.g. 11HEAD000000",
        ));
    }
    let code = format!("{prefix}{dimension}{direction}{filter}");
    check_code(&code)?;
    Ok(code)
}

/// The nine channels of a motion (J211 axes): AC, AA and AV in x, y, z, with the filter letter
/// of each class (`0` when unfiltered, `S` for a class without a letter).
pub fn motion_channels(
    ch: &Channels,
    prefix: &str,
    cfc_accel: Option<f64>,
    cfc_rate: Option<f64>,
) -> Result<Vec<ChannelOut>, ImpactError> {
    let n = ch.t.len();
    if n < 2 {
        return Err(ImpactError::TooShort {
            what: "an ISO-MME channel",
            needed: 2,
            got: n,
        });
    }
    let dt = (ch.t[n - 1] - ch.t[0]) / (n - 1) as f64;
    let letter = |c: Option<f64>| c.map_or('0', |c| letter_of(c).unwrap_or('S'));
    type Group<'a> = (
        &'a str,
        &'a str,
        &'a str,
        Option<f64>,
        &'a [kinematics::Vec3],
    );
    let groups: [Group; 3] = [
        ("AC", "acceleration", "m/(s*s)", cfc_accel, &ch.accel),
        (
            "AA",
            "angular acceleration",
            "rad/(s*s)",
            cfc_accel,
            &ch.ang_accel,
        ),
        ("AV", "angular velocity", "rad/s", cfc_rate, &ch.ang_rate),
    ];
    let mut out = Vec::with_capacity(9);
    for (dim, what, unit, cfc, series) in groups {
        for (k, dir) in ['X', 'Y', 'Z'].into_iter().enumerate() {
            out.push(ChannelOut {
                code: channel_code(prefix, dim, dir, letter(cfc))?,
                name: format!("Head {what} {dir}"),
                unit: unit.to_owned(),
                cfc,
                dt,
                t0: ch.t[0],
                values: series.iter().map(|v| v[k]).collect(),
            });
        }
    }
    Ok(out)
}

fn line(out: &mut String, key: &str, value: &str) {
    out.push_str(&format!("{key:<KEY_WIDTH$}:{value}\n"));
}

fn opt_number(x: Option<f64>) -> String {
    x.map_or_else(|| NOVALUE.to_owned(), fmt_number)
}

/// The files of test `test` (paths relative to the test folder, text), ready to write.
pub fn write_test(
    test: &str,
    title: &str,
    channels: &[ChannelOut],
) -> Result<Vec<(PathBuf, String)>, ImpactError> {
    if test.is_empty()
        || test.len() > 64
        || !test
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    {
        return Err(ImpactError::bad(
            "test name",
            test,
            "use 1 to 64 letters, digits, '_' or '-' (it names the files)",
        ));
    }
    if channels.len() > 999 {
        return Err(ImpactError::bad(
            "number of channels",
            channels.len(),
            "ISO-MME numbers channels 001 to 999",
        ));
    }
    let mut files = Vec::with_capacity(channels.len() + 2);
    let mut mme = String::new();
    line(&mut mme, "Data format edition number", "1.6");
    line(&mut mme, "Laboratory name", NOVALUE);
    line(&mut mme, "Laboratory contact name", NOVALUE);
    line(&mut mme, "Laboratory test ref. number", test);
    line(&mut mme, "Customer name", NOVALUE);
    line(&mut mme, "Customer test ref. number", NOVALUE);
    line(
        &mut mme,
        "Title",
        if title.is_empty() { NOVALUE } else { title },
    );
    line(&mut mme, "Medium No./number of media", "1/1");
    line(&mut mme, "Timestamp", NOVALUE);
    line(&mut mme, "Type of the test", NOVALUE);
    line(&mut mme, "Date of the test", NOVALUE);
    line(&mut mme, "Number of test objects", "1");
    line(&mut mme, "Name of test object 1", "head");
    line(
        &mut mme,
        "Comments",
        "written by gyrofree; axes SAE J211 (x forward, y right, z down)",
    );
    files.push((PathBuf::from(format!("{test}.mme")), mme));

    let mut chn = String::new();
    line(&mut chn, "Instrumentation standard", "SAE J211");
    line(&mut chn, "Number of channels", &channels.len().to_string());
    for (i, c) in channels.iter().enumerate() {
        line(
            &mut chn,
            &format!("Name of channel {:03}", i + 1),
            &format!("{} / {}", c.code, c.name),
        );
    }
    files.push((PathBuf::from("Channel").join(format!("{test}.chn")), chn));

    for (i, c) in channels.iter().enumerate() {
        check_code(&c.code)?;
        if c.values.is_empty() {
            return Err(ImpactError::TooShort {
                what: "an ISO-MME channel",
                needed: 1,
                got: 0,
            });
        }
        if let Some(index) = c.values.iter().position(|v| !v.is_finite()) {
            return Err(ImpactError::NonFinite {
                what: "a channel value",
                index,
            });
        }
        if !(c.dt.is_finite() && c.dt > 0.0 && c.t0.is_finite()) {
            return Err(ImpactError::bad(
                "sampling interval",
                c.dt,
                "must be positive",
            ));
        }
        let (imax, vmax) =
            c.values
                .iter()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |b, (k, &v)| if v > b.1 { (k, v) } else { b },
                );
        let (imin, vmin) =
            c.values.iter().enumerate().fold(
                (0, f64::INFINITY),
                |b, (k, &v)| if v < b.1 { (k, v) } else { b },
            );
        let time = |k: usize| c.t0 + k as f64 * c.dt;
        let dir = &c.code[14..15];
        let mut s = String::new();
        line(&mut s, "Instrumentation standard", "SAE J211");
        line(&mut s, "Name of the channel", &c.name);
        line(&mut s, "Laboratory channel code", NOVALUE);
        line(&mut s, "Customer channel code", NOVALUE);
        line(&mut s, "Channel code", &c.code);
        line(&mut s, "Test object number", "1");
        line(&mut s, "Name of test object", "head");
        line(&mut s, "Location", &c.code[2..6]);
        line(&mut s, "Direction", dir);
        line(&mut s, "Data source", "gyrofree");
        line(&mut s, "Channel frequency class", &opt_number(c.cfc));
        line(&mut s, "Unit", &c.unit);
        line(&mut s, "Reference system", NOVALUE);
        line(&mut s, "Transducer type", NOVALUE);
        line(&mut s, "Pre-filter type", NOVALUE);
        line(&mut s, "Cut off frequency", NOVALUE);
        line(&mut s, "Channel amplitude class", NOVALUE);
        line(&mut s, "Sampling interval", &fmt_number(c.dt));
        line(&mut s, "Bit resolution", NOVALUE);
        line(&mut s, "Time of first sample", &fmt_number(c.t0));
        line(&mut s, "Number of samples", &c.values.len().to_string());
        line(&mut s, "Reference channel", "implicit");
        line(&mut s, "First global maximum value", &fmt_number(vmax));
        line(&mut s, "Time of maximum value", &fmt_number(time(imax)));
        line(&mut s, "First global minimum value", &fmt_number(vmin));
        line(&mut s, "Time of minimum value", &fmt_number(time(imin)));
        for v in &c.values {
            s.push_str(&fmt_number(*v));
            s.push('\n');
        }
        files.push((
            PathBuf::from("Channel").join(format!("{test}.{:03}", i + 1)),
            s,
        ));
    }
    Ok(files)
}

// ---------------------------------------------------------------------------------------------
// Reading

/// Windows-1252 characters of the bytes 0x80–0x9F (the five undefined bytes map to the
/// ISO-8859-1 control character of the same code).
const CP1252_HIGH: [char; 32] = [
    '€', '\u{81}', '‚', 'ƒ', '„', '…', '†', '‡', 'ˆ', '‰', 'Š', '‹', 'Œ', '\u{8D}', 'Ž', '\u{8F}',
    '\u{90}', '‘', '’', '“', '”', '•', '–', '—', '˜', '™', 'š', '›', 'œ', '\u{9D}', 'ž', 'Ÿ',
];

/// Decodes the bytes of an ISO-MME text file: UTF-8 (BOM dropped), else Windows-1252.
pub fn decode_text(bytes: &[u8]) -> String {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    match std::str::from_utf8(bytes) {
        Ok(s) => s.to_owned(),
        Err(_) => bytes
            .iter()
            .map(|&b| match b {
                0x80..=0x9F => CP1252_HIGH[(b - 0x80) as usize],
                _ => b as char,
            })
            .collect(),
    }
}

/// Header lines of an ISO-MME file, in file order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    /// `(key, value)` with both trimmed; `None` for `NOVALUE` or an empty value.
    pub entries: Vec<(String, Option<String>)>,
}

fn norm_key(k: &str) -> String {
    k.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .to_lowercase()
}

impl Header {
    /// The value of the first entry named `key` (case and inner spacing ignored); `None` when
    /// absent or `NOVALUE`.
    pub fn get(&self, key: &str) -> Option<&str> {
        let k = norm_key(key);
        self.entries
            .iter()
            .find(|(name, _)| norm_key(name) == k)
            .and_then(|(_, v)| v.as_deref())
    }
}

/// Splits `Key :Value` at the first colon; `None` for a line without one.
fn split_line(line: &str) -> Option<(String, Option<String>)> {
    let (k, v) = line.split_once(':')?;
    let k = k.trim();
    if k.is_empty() {
        return None;
    }
    let v = v.trim();
    let v = (!v.is_empty() && !v.eq_ignore_ascii_case(NOVALUE)).then(|| v.to_owned());
    Some((k.to_owned(), v))
}

/// Parses a header-only file (`.mme`, `.chn`): lines without a colon are ignored.
pub fn parse_header(text: &str) -> Header {
    Header {
        entries: text
            .lines()
            .filter_map(|l| split_line(l.trim_end_matches('\r')))
            .collect(),
    }
}

/// A channel as read.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelIn {
    /// The file.
    pub path: String,
    /// Every header line.
    pub header: Header,
    /// The channel code (header `Channel code`).
    pub code: String,
    /// The unit (header `Unit`), if given.
    pub unit: Option<String>,
    /// Sampling interval, s.
    pub dt: f64,
    /// Time of the first sample, s.
    pub t0: f64,
    /// The samples; `None` where the file says `NOVALUE`.
    pub values: Vec<Option<f64>>,
    /// 1-based file line of the first sample.
    pub first_line: usize,
}

fn number(h: &Header, key: &str, path: &str) -> Result<Option<f64>, ImpactError> {
    match h.get(key) {
        None => Ok(None),
        Some(v) => v
            .replace(',', ".")
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .map(Some)
            .ok_or_else(|| ImpactError::IsoMme {
                path: path.to_owned(),
                line: 0,
                message: format!("header '{key}' is '{v}', not a number"),
            }),
    }
}

/// Parses one channel file (`T.001`): header lines up to the first line without a colon, then
/// one sample per line.
pub fn parse_channel(text: &str, path: &str) -> Result<ChannelIn, ImpactError> {
    let err = |line: usize, message: String| ImpactError::IsoMme {
        path: path.to_owned(),
        line,
        message,
    };
    let mut header = Header::default();
    let mut values = Vec::new();
    let mut in_data = false;
    let mut first_line = 0;
    for (i, raw) in text.lines().enumerate() {
        let l = raw.trim_end_matches('\r').trim();
        if l.is_empty() {
            continue;
        }
        if !in_data {
            if let Some(e) = split_line(l) {
                header.entries.push(e);
                continue;
            }
            in_data = true;
            first_line = i + 1;
        }
        if l.eq_ignore_ascii_case(NOVALUE) {
            values.push(None);
            continue;
        }
        match l.parse::<f64>() {
            Ok(x) if x.is_finite() => values.push(Some(x)),
            _ => return Err(err(i + 1, format!("'{l}' is not a sample value"))),
        }
    }
    let code = header
        .get("Channel code")
        .ok_or_else(|| err(0, "no 'Channel code' header".into()))?
        .to_owned();
    let dt = number(&header, "Sampling interval", path)?
        .filter(|d| *d > 0.0)
        .ok_or_else(|| {
            err(
                0,
                "no positive 'Sampling interval' (explicit time channels are not supported)".into(),
            )
        })?;
    let t0 = number(&header, "Time of first sample", path)?.unwrap_or(0.0);
    if let Some(n) = number(&header, "Number of samples", path)?
        && n != values.len() as f64
    {
        return Err(err(
            0,
            format!(
                "'Number of samples' says {n} but the file holds {} samples",
                values.len()
            ),
        ));
    }
    if values.is_empty() {
        return Err(err(0, "the channel has no samples".into()));
    }
    Ok(ChannelIn {
        path: path.to_owned(),
        unit: header.get("Unit").map(str::to_owned),
        header,
        code,
        dt,
        t0,
        values,
        first_line,
    })
}

/// A test folder as read.
#[derive(Clone, Debug, PartialEq)]
pub struct TestIn {
    /// The test name (stem of the `.mme` file).
    pub test: String,
    /// The `.mme` header.
    pub mme: Header,
    /// The channels listed in the `.chn` file (or, without one, every `T.NNN` file).
    pub channels: Vec<ChannelIn>,
}

fn read_bytes(p: &Path) -> Result<Vec<u8>, ImpactError> {
    std::fs::read(p).map_err(|source| ImpactError::Io {
        path: p.display().to_string(),
        source,
    })
}

fn entries(dir: &Path) -> Result<Vec<PathBuf>, ImpactError> {
    let rd = std::fs::read_dir(dir).map_err(|source| ImpactError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    Ok(v)
}

fn find_ci(dir: &Path, name: &str) -> Result<Option<PathBuf>, ImpactError> {
    Ok(entries(dir)?.into_iter().find(|p| {
        p.file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.eq_ignore_ascii_case(name))
    }))
}

/// Reads a test folder written by any ISO-MME tool.
pub fn read_folder(dir: &Path) -> Result<TestIn, ImpactError> {
    let folder_err = |message: String| ImpactError::IsoMme {
        path: dir.display().to_string(),
        line: 0,
        message,
    };
    let mmes: Vec<PathBuf> = entries(dir)?
        .into_iter()
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| e.eq_ignore_ascii_case("mme"))
        })
        .collect();
    let mme_path = match mmes.as_slice() {
        [one] => one.clone(),
        [] => {
            return Err(folder_err(
                "no .mme file: not an ISO-MME test folder".into(),
            ));
        }
        _ => {
            return Err(folder_err(format!(
                "{} .mme files; an ISO-MME test folder holds one",
                mmes.len()
            )));
        }
    };
    let test = mme_path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("")
        .to_owned();
    let mme = parse_header(&decode_text(&read_bytes(&mme_path)?));
    let channel_dir = find_ci(dir, "Channel")?
        .filter(|p| p.is_dir())
        .ok_or_else(|| folder_err("no Channel folder".into()))?;
    let mut numbers: Vec<String> = Vec::new();
    if let Some(chn) = find_ci(&channel_dir, &format!("{test}.chn"))? {
        let h = parse_header(&decode_text(&read_bytes(&chn)?));
        for (k, _) in &h.entries {
            let nk = norm_key(k);
            if let Some(num) = nk.strip_prefix("name of channel ") {
                numbers.push(num.trim().to_owned());
            }
        }
    } else {
        for p in entries(&channel_dir)? {
            if let Some(ext) = p.extension().and_then(|e| e.to_str())
                && !ext.is_empty()
                && ext.bytes().all(|b| b.is_ascii_digit())
                && p.file_stem()
                    .and_then(|s| s.to_str())
                    .is_some_and(|s| s.eq_ignore_ascii_case(&test))
            {
                numbers.push(ext.to_owned());
            }
        }
    }
    let mut channels = Vec::with_capacity(numbers.len());
    for num in numbers {
        let name = format!("{test}.{num}");
        let p = find_ci(&channel_dir, &name)?
            .ok_or_else(|| folder_err(format!("the channel file Channel/{name} is missing")))?;
        let text = decode_text(&read_bytes(&p)?);
        channels.push(parse_channel(&text, &p.display().to_string())?);
    }
    Ok(TestIn {
        test,
        mme,
        channels,
    })
}

/// The factor to m/s² of an acceleration unit as ISO-MME files write it (`m/(s*s)`, `m/s2`,
/// `m/s^2`, `m/s**2`, `m/s²`, `g`); `None` for anything else.
pub fn accel_unit_factor(unit: &str) -> Option<f64> {
    let u: String = unit.chars().filter(|c| !c.is_whitespace()).collect();
    match u.to_lowercase().as_str() {
        "m/(s*s)" | "m/s2" | "m/s^2" | "m/s**2" | "m/s²" | "m/(s^2)" | "m*s^-2" | "m/s/s" => {
            Some(1.0)
        }
        "g" | "g0" | "gn" => Some(crate::hic::G),
        _ => None,
    }
}
