//! `gyrofree import mimu4444bt FILE --out DIR` and `gyrofree import array-csv FILE --layout L
//! --map M --out DIR`: a device recording as an array layout, a sensor-data CSV and a
//! reference-rate CSV (library: `arrays::import`).
//!
//! The three files appear only when the whole import succeeded (all three written to
//! temporary files, then renamed), and none may be an input.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use arrays::import::{Imported, from_mimu, read_column_map, read_csv};
use formats::DataWriter;

use crate::error::{CliResult, bad_input, failure};
use crate::output::{Outputs, write_error};

/// Flags of `gyrofree import mimu4444bt`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Example:\n  gyrofree import mimu4444bt exp_1.bin --out mimu")]
pub struct Args {
    /// The MIMU4444BT binary recording.
    pub file: PathBuf,
    /// The folder for layout.csv, data.csv and reference.csv (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

/// Flags of `gyrofree import array-csv`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "The map is a CSV with the columns source,target[,scale][,offset]: target is t, \
                  a sensor of the layout or ang_rate_x|y|z (a reference); the value written is \
                  scale·value + offset.\n\nExample:\n  gyrofree import array-csv log.csv \
                  --layout array.csv --map map.csv --out imported"
)]
pub struct CsvArgs {
    /// The logger's CSV file.
    pub file: PathBuf,
    /// The array layout (its sensors name the data columns written).
    #[arg(long)]
    pub layout: PathBuf,
    /// The column map.
    #[arg(long)]
    pub map: PathBuf,
    /// The folder for layout.csv, data.csv and (with a rate in the map) reference.csv.
    #[arg(long)]
    pub out: PathBuf,
}

fn write(imp: &Imported, out_dir: &Path, inputs: &[(&str, &Path)]) -> CliResult {
    std::fs::create_dir_all(out_dir)
        .map_err(|e| failure(format!("cannot create {}: {e}", out_dir.display())))?;
    let layout_path = out_dir.join("layout.csv");
    let data_path = out_dir.join("data.csv");
    let ref_path = out_dir.join("reference.csv");
    let mut outputs: Vec<(&str, &Path)> = vec![("layout", &layout_path), ("data", &data_path)];
    if imp.reference.is_some() {
        outputs.push(("reference", &ref_path));
    }
    let out = Outputs::new(inputs, &outputs)?;
    // Build everything in memory first: nothing is renamed into place before all three are
    // complete.
    let mut layout = Vec::new();
    arrays::layout::write_array_layout(&mut layout, &imp.layout)
        .map_err(|e| failure(format!("cannot write {}: {e}", layout_path.display())))?;
    let names: Vec<&str> = imp.layout.layout.names().collect();
    let mut w = DataWriter::new(Vec::new(), names.iter().copied())
        .map_err(|e| failure(format!("cannot write {}: {e}", data_path.display())))?;
    for (t, row) in imp.t.iter().zip(&imp.rows) {
        w.write(*t, row)
            .map_err(|e| failure(format!("cannot write {}: {e}", data_path.display())))?;
    }
    let data = w
        .finish()
        .map_err(|e| failure(format!("cannot write {}: {e}", data_path.display())))?;
    let mut reference = Vec::new();
    if let Some(r) = &imp.reference {
        arrays::evaluate::write_reference(&mut reference, r)
            .map_err(|e| failure(format!("cannot write {}: {e}", ref_path.display())))?;
    }
    // Every file is written to its temporary first; only when all are complete are they
    // renamed into place (a failure while writing the data had left a new layout.csv beside
    // an old or missing data.csv).
    let mut files = vec![(&layout_path, layout), (&data_path, data)];
    if imp.reference.is_some() {
        files.push((&ref_path, reference));
    }
    let mut pending = Vec::with_capacity(files.len());
    for (path, bytes) in &files {
        let mut w = out.create(path)?;
        w.write_all(bytes).map_err(write_error(path))?;
        w.flush().map_err(write_error(path))?;
        pending.push(w);
    }
    for w in pending {
        w.commit()?;
    }
    for n in &imp.notes {
        eprintln!("gyrofree: {n}");
    }
    Ok(())
}

/// Runs `import mimu4444bt`.
pub fn run(args: &Args) -> CliResult {
    let rec = arrays::mimu::read_mimu4444bt(&args.file)?;
    let imp = from_mimu(&rec).map_err(bad_input)?;
    write(&imp, &args.out, &[("FILE", &args.file)])
}

/// Runs `import array-csv`.
pub fn run_csv(args: &CsvArgs) -> CliResult {
    let layout = crate::plausible::read_array_layout(&args.layout)?;
    let map = read_column_map(&args.map).map_err(bad_input)?;
    let imp = read_csv(&args.file, layout, &map).map_err(bad_input)?;
    write(
        &imp,
        &args.out,
        &[
            ("FILE", &args.file),
            ("--layout", &args.layout),
            ("--map", &args.map),
        ],
    )
}
