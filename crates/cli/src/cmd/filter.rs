//! `gyrofree filter`: the SAE J211-1 CFC filter on every column of a CSV but `t`.
//!
//! Any CSV with a `t` column (uniformly sampled, s) and numeric columns: a motion, a sensor
//! data file, anything. Each column is filtered forward then backward (zero phase) with the
//! standard's difference equation (crate `impact`, module `cfc`); the header and column order
//! are kept, and a `#` comment line before the header records the filter.

use std::io::Write;
use std::path::PathBuf;

use clap::ValueEnum;
use impact::cfc::{self, DesignConstant, FilterOptions, Padding};

use crate::error::{CliError, CliResult, bad_input};
use crate::output::{Outputs, write_error};

/// End handling of the filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PadArg {
    /// Point reflection about each end value (default).
    Reflect,
    /// The end values repeated.
    Hold,
    /// None: each pass starts from the steady state of its first value.
    None,
}

/// Flags of `gyrofree filter`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  gyrofree filter --cfc 60 --in motion.csv --out motion_cfc60.csv\n  \
                        gyrofree filter --cfc A --iso --in data.csv --out data_cfc1000.csv"
)]
pub struct Args {
    /// Channel frequency class: 1000, 600, 180, 60 (or A, B, C, D), or any positive number.
    #[arg(long, value_name = "C")]
    pub cfc: String,
    /// The CSV to filter (a `t` column and numeric columns).
    #[arg(long = "in", value_name = "X.csv")]
    pub input: PathBuf,
    /// The filtered CSV to write.
    #[arg(long = "out", value_name = "Y.csv")]
    pub output: PathBuf,
    /// Use the ISO 6487 design constant 25/12 instead of SAE J211's 2.0775.
    #[arg(long)]
    pub iso: bool,
    /// End handling.
    #[arg(long, value_enum, default_value = "reflect")]
    pub padding: PadArg,
    /// Length of the end extension, ms (SAE J211-1 recommends at least 10).
    #[arg(long, value_name = "MS", default_value_t = 10.0, value_parser = crate::args::parse_nonneg)]
    pub pad_ms: f64,
    /// Columns to copy unfiltered, as their text (e.g. reconstruct's diagnostics:
    /// --keep branches,separation).
    #[arg(long, value_name = "COLS", value_delimiter = ',')]
    pub keep: Vec<String>,
}

/// A numeric CSV read whole: header names and columns.
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Columns, one vector per header name (empty for a kept column).
    pub columns: Vec<Vec<f64>>,
    /// The cells of the kept columns as text (empty for the others).
    pub text: Vec<Vec<String>>,
}

/// A CSV opened as the small-table commands read it (`#` comment lines, fields trimmed), its
/// header read.
pub struct CsvInput {
    /// The path as shown in messages.
    pub shown: String,
    /// The reader, positioned after the header.
    pub reader: csv::Reader<std::io::BufReader<std::fs::File>>,
    /// The column names.
    pub header: Vec<String>,
}

/// Opens `path` as a [`CsvInput`]; a missing file or a bad header is bad input, named.
pub fn open_csv(path: &std::path::Path) -> CliResult<CsvInput> {
    let shown = path.display().to_string();
    let file =
        std::fs::File::open(path).map_err(|e| bad_input(format!("cannot read {shown}: {e}")))?;
    let mut reader = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        // Rows of another width are refused by `next_record`, which skips blank lines first.
        .flexible(true)
        .from_reader(std::io::BufReader::new(file));
    let record = reader.headers().map_err(csv_error(&shown))?;
    let line = record.position().map_or(1, |p| p.line());
    let header: Vec<String> = record.iter().map(str::to_owned).collect();
    if let [only] = header.as_slice()
        && let Some(message) = formats::foreign_header(only)
    {
        return Err(bad_input(format!("{shown}, line {line}: {message}")));
    }
    Ok(CsvInput {
        shown,
        reader,
        header,
    })
}

/// Reads the next row of `input` into `rec`, skipping blank lines (a line of white space reads
/// as one empty field); `Ok(false)` at the end. A row of another width than the header is bad
/// input naming the line.
pub fn next_record(input: &mut CsvInput, rec: &mut csv::StringRecord) -> CliResult<bool> {
    loop {
        if !input
            .reader
            .read_record(rec)
            .map_err(csv_error(&input.shown))?
        {
            return Ok(false);
        }
        if rec.len() == 1 && rec[0].is_empty() && input.header.len() > 1 {
            continue;
        }
        if rec.len() == input.header.len() {
            return Ok(true);
        }
        let line = rec.position().map_or(0, |p| p.line());
        let hint = if rec.len() == input.header.len() + 1 && rec.iter().next_back() == Some("") {
            " (a separator at the end of the line?)".to_owned()
        } else if rec.len() == 1
            && let Some(hint) = formats::foreign_row_hint(rec[0].as_bytes())
        {
            hint
        } else {
            String::new()
        };
        return Err(bad_input(format!(
            "{}, line {line}: {} fields where the header has {}{hint}",
            input.shown,
            rec.len(),
            input.header.len()
        )));
    }
}

/// A CSV error of the file shown as `shown`, as bad input naming the line.
pub fn csv_error(shown: &str) -> impl Fn(csv::Error) -> CliError + Copy + '_ {
    move |e: csv::Error| {
        let line = e.position().map_or(0, |p| p.line());
        bad_input(format!(
            "{shown}, line {line}: {}",
            e.to_string().trim_end_matches('.')
        ))
    }
}

/// Reads a numeric CSV (`#` comment lines allowed) whole; the columns named in `keep` are
/// kept as text.
pub fn read_table(path: &std::path::Path, keep: &[String]) -> CliResult<Table> {
    let mut input = open_csv(path)?;
    let (shown, header) = (input.shown.clone(), input.header.clone());
    if let Some(i) = header.iter().position(String::is_empty) {
        let hint = if i + 1 == header.len() {
            " (a separator at the end of the line?)"
        } else {
            ""
        };
        return Err(bad_input(format!(
            "{shown}: the header has an empty column name{hint}"
        )));
    }
    if let Some(k) = keep.iter().find(|k| !header.contains(k)) {
        return Err(bad_input(format!("--keep: {shown} has no column '{k}'")));
    }
    let kept: Vec<bool> = header.iter().map(|h| keep.contains(h)).collect();
    let mut columns = vec![Vec::new(); header.len()];
    let mut text = vec![Vec::new(); header.len()];
    let mut rec = csv::StringRecord::new();
    let mut rows = 0;
    while next_record(&mut input, &mut rec)? {
        let line = rec.position().map_or(0, |p| p.line());
        for (k, cell) in rec.iter().enumerate() {
            if kept[k] {
                text[k].push(cell.to_owned());
                continue;
            }
            let v = cell
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    let what = if cell.is_empty() {
                        "the cell is empty".to_owned()
                    } else if cell.contains(',') {
                        format!(
                            "'{}' is not a number: gyrofree reads '.' as the decimal point and \
                             no thousands separator",
                            formats::excerpt(cell)
                        )
                    } else {
                        format!("'{}' is not a finite number", formats::excerpt(cell))
                    };
                    bad_input(format!(
                        "{shown}, line {line}, column '{}': {what} (copy such a column \
                         unfiltered with --keep {})",
                        formats::excerpt(&header[k]),
                        formats::excerpt(&header[k])
                    ))
                })?;
            columns[k].push(v);
        }
        rows += 1;
    }
    if rows == 0 {
        return Err(bad_input(format!("{shown}: the file has no samples")));
    }
    Ok(Table {
        header,
        columns,
        text,
    })
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let cfc = cfc::parse_cfc(&args.cfc).map_err(|e| bad_input(format!("--cfc: {e}")))?;
    let out = Outputs::new(&[("--in", &args.input)], &[("--out", &args.output)])?;
    if args.keep.iter().any(|k| k == "t") {
        return Err(bad_input("--keep: 't' is never filtered"));
    }
    let table = read_table(&args.input, &args.keep)?;
    let shown = args.input.display();
    let tcol = table.header.iter().position(|h| h == "t").ok_or_else(|| {
        let hint = formats::similar_column(&table.header, "t")
            .map(|h| {
                format!(
                    " (column '{}' looks like it: name the column exactly 't', with the \
                         times in seconds)",
                    formats::excerpt(h)
                )
            })
            .unwrap_or_default();
        bad_input(format!("{shown} has no column 't'{hint}"))
    })?;
    let t = &table.columns[tcol];
    let dt = impact::sample_interval(t).map_err(|e| bad_input(format!("{shown}: {e}")))?;
    let duration = args.pad_ms * 1e-3;
    let opts = FilterOptions {
        constant: if args.iso {
            DesignConstant::Iso6487
        } else {
            DesignConstant::SaeJ211
        },
        padding: match args.padding {
            PadArg::Reflect => Padding::Reflect { duration },
            PadArg::Hold => Padding::Hold { duration },
            PadArg::None => Padding::None,
        },
    };
    let mut filtered = Vec::with_capacity(table.columns.len());
    for (k, col) in table.columns.iter().enumerate() {
        if k == tcol || args.keep.contains(&table.header[k]) {
            filtered.push(col.clone());
            continue;
        }
        filtered.push(
            cfc::filter_uniform(col, dt, cfc, &opts)
                .map_err(|e| bad_input(format!("{shown}, column '{}': {e}", table.header[k])))?,
        );
    }
    let err = write_error(&args.output);
    let mut w = out.create(&args.output)?;
    let pad = match opts.padding {
        Padding::Reflect { .. } => format!("point-reflection padding {} ms", args.pad_ms),
        Padding::Hold { .. } => format!("hold padding {} ms", args.pad_ms),
        Padding::None => "no padding".to_owned(),
    };
    writeln!(
        w,
        "# SAE J211-1 CFC {} filter (k = {}, forward-backward, {pad}) of {}",
        formats::fmt_f64(cfc),
        opts.constant.value(),
        args.input
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    )
    .map_err(&err)?;
    writeln!(w, "{}", table.header.join(",")).map_err(&err)?;
    let mut line = String::new();
    for i in 0..t.len() {
        line.clear();
        for (k, col) in filtered.iter().enumerate() {
            if k > 0 {
                line.push(',');
            }
            match table.text[k].get(i) {
                Some(cell) if cell.contains([',', '"', '\n']) => {
                    line.push('"');
                    line.push_str(&cell.replace('"', "\"\""));
                    line.push('"');
                }
                Some(cell) => line.push_str(cell),
                None => line.push_str(&formats::fmt_f64(col[i])),
            }
        }
        line.push('\n');
        w.write_all(line.as_bytes()).map_err(&err)?;
    }
    w.commit()?;
    let columns = table
        .header
        .iter()
        .filter(|h| *h != "t" && !args.keep.contains(h))
        .count();
    eprintln!(
        "filtered {columns} column{} of {} samples with CFC {} (sample rate {} Hz): {}",
        if columns == 1 { "" } else { "s" },
        t.len(),
        formats::fmt_f64(cfc),
        cfc::hz(1.0 / dt),
        args.output.display()
    );
    Ok(())
}
