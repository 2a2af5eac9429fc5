//! Hostile input to the CSV layer: unbounded lines and headers, names that would not read back,
//! dialect variants (quotes, `\r\n`, `\r`, byte-order mark, blank lines) and reads in pieces.

use crate::err_layout as layout_err;
use std::io::{self, Read};

use formats::{
    DataMatch, DataReader, DataWriter, LayoutTable, MAX_FIELDS, MAX_LINE, parse_layout,
    write_layout, write_layout_table,
};
use kinematics::{Layout, Sensor, Vec3};
use proptest::prelude::*;

/// A source that counts what is taken from it.
struct Counted<R> {
    inner: R,
    taken: u64,
}

impl<R: Read> Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.taken += n as u64;
        Ok(n)
    }
}

/// A source that gives one byte per read (every buffer boundary case at once).
struct Trickle<'a>(&'a [u8]);

impl Read for Trickle<'_> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match (self.0.split_first(), buf.first_mut()) {
            (Some((&b, rest)), Some(slot)) => {
                *slot = b;
                self.0 = rest;
                Ok(1)
            }
            _ => Ok(0),
        }
    }
}

#[test]
fn a_gigabyte_of_nul_bytes_is_refused_after_one_line_length() {
    let mut src = Counted {
        inner: io::repeat(0).take(1 << 30),
        taken: 0,
    };
    let e = parse_layout(&mut src, "nul.bin").unwrap_err().to_string();
    assert_eq!(
        e,
        format!("nul.bin, line 1: the line is longer than {MAX_LINE} bytes (is this a CSV file?)")
    );
    // Reading stopped after about one line's worth: memory is bounded by it, not by the file.
    assert!(src.taken <= 2 * MAX_LINE as u64, "read {} bytes", src.taken);

    let layout = Layout::new(vec![Sensor::new("a", Vec3::x(), Vec3::y()).unwrap()]).unwrap();
    let data = format!("t,a\n0,1\n1,{}\n", "9".repeat(2 * MAX_LINE));
    let mut r = DataReader::new(data.as_bytes(), "D.csv", &layout, DataMatch::default()).unwrap();
    let mut row = [0.0];
    r.next_into(&mut row).unwrap();
    let e = r.next_into(&mut row).unwrap_err().to_string();
    assert!(
        e.starts_with("D.csv, line 3: the line is longer than"),
        "{e}"
    );
}

#[test]
fn a_huge_header_is_refused_and_never_echoed() {
    let wide = (0..MAX_FIELDS + 5)
        .map(|i| format!("c{i}"))
        .collect::<Vec<_>>()
        .join(",");
    let e = layout_err(&format!("{wide}\n"));
    assert_eq!(
        e,
        format!(
            "L.csv, line 1: the header has {} columns, more than the {MAX_FIELDS} allowed",
            MAX_FIELDS + 5
        )
    );
    // A wide header that is allowed but lacks a column: the message lists only its start.
    let wide = (0..5000).map(|i| format!("column{i}")).collect::<Vec<_>>();
    let e = layout_err(&format!("{}\n", wide.join(",")));
    assert!(e.contains("has no column 'name'"), "{e}");
    assert!(e.ends_with("(5000 columns))"), "{e}");
    assert!(e.len() < 300, "{} characters", e.len());
    // A long cell is quoted in part.
    let e = layout_err(&format!(
        "name,x,y,z,dx,dy,dz\na,{},0,0,1,0,0\n",
        "x".repeat(5000)
    ));
    assert!(e.starts_with("L.csv, line 2, column 'x': 'xxxx"), "{e}");
    assert!(e.len() < 150, "{e}");
}

#[test]
fn rows_of_the_wrong_width_name_their_line() {
    let h = "name,x,y,z,dx,dy,dz\n";
    assert_eq!(
        layout_err(&format!("{h}a,0,0,0,1,0,0,5,6\n")),
        "L.csv, line 2: 9 fields where the header has 7"
    );
    assert_eq!(
        layout_err(&format!("{h}\"a\",0,0,0,1,0,0,5\n")),
        "L.csv, line 2: 8 fields where the header has 7"
    );
}

#[test]
fn names_that_would_not_read_back_are_refused_on_reading() {
    let h = "name,x,y,z,dx,dy,dz\n";
    let row = ",0,0,0,1,0,0\n";
    let e = |name: &str| layout_err(&format!("{h}{name}{row}"));
    assert_eq!(
        e("t"),
        "L.csv, line 2, column 'name': a sensor cannot be named 't': that is the time column of \
         data files"
    );
    assert_eq!(
        e("\"a,b\""),
        "L.csv, line 2, column 'name': the sensor name 'a,b' contains a comma, which gyrofree's \
         CSV files do not allow in names"
    );
    assert!(e("\"a\"\"b\"").contains("contains a double quote"));
    assert!(e("\"a\tb\"").contains("contains a control character"));
    assert!(e("\"a").contains("column 'name': a quoted field is not closed on its line"));
    assert!(e("\"a\"x").contains("text after the closing quote"));
    // Duplicates after trimming (and after unquoting) are duplicates.
    assert_eq!(
        layout_err(&format!("{h}a{row}  a \t{row}")),
        "L.csv, line 3, column 'name': duplicate sensor name 'a' (first on line 2)"
    );
    assert!(layout_err(&format!("{h}a{row}\" a\"{row}")).contains("duplicate sensor name 'a'"));
    // A unit label follows the same rule.
    let e = layout_err("name,x,y,z,dx,dy,dz,unit\na,0,0,0,1,0,0,\"u,1\"\n");
    assert!(
        e.starts_with("L.csv, line 2, column 'unit': the unit label 'u,1'"),
        "{e}"
    );
}

#[test]
fn writers_refuse_names_that_would_not_read_back() {
    for bad in ["t", "a,b", "a\"b", "a\nb", " a", "a ", "#a", "", "a\u{0}"] {
        // The kinematics crate refuses some of these itself (an empty name).
        let sensor = Sensor::new(bad, Vec3::x(), Vec3::y());
        if let Ok(layout) = sensor.map(|s| Layout::new(vec![s]).unwrap()) {
            let mut buf = Vec::new();
            let e = write_layout(&mut buf, &layout, false, None).unwrap_err();
            assert_eq!(e.kind(), io::ErrorKind::InvalidInput, "{bad:?}");
            assert!(buf.is_empty(), "{bad:?}: nothing written");
        }
        if bad != "t" {
            let e = DataWriter::new(Vec::new(), [bad]).err().expect(bad);
            assert_eq!(e.kind(), io::ErrorKind::InvalidInput, "{bad:?}: {e}");
        }
    }
    assert!(DataWriter::new(Vec::new(), ["a", "a"]).is_err());
    let layout = Layout::new(vec![Sensor::new("a", Vec3::x(), Vec3::y()).unwrap()]).unwrap();
    let mut t = LayoutTable::new(layout);
    t.unit = Some(vec!["imu,1".into()]);
    assert!(write_layout_table(&mut Vec::new(), &t, false).is_err());
}

#[test]
fn dialect_variants_read_alike() {
    let plain = "# c\nname,x,y,z,dx,dy,dz\na,0.5,0,0,0,1,0\nb,0,0.5,0,0,0,1\n";
    let reference = parse_layout(plain.as_bytes(), "L.csv").unwrap();
    for text in [
        "\u{feff}name,x,y,z,dx,dy,dz\na,0.5,0,0,0,1,0\nb,0,0.5,0,0,0,1\n",
        "name,x,y,z,dx,dy,dz\r\na,0.5,0,0,0,1,0\r\nb,0,0.5,0,0,0,1\r\n",
        "name,x,y,z,dx,dy,dz\ra,0.5,0,0,0,1,0\rb,0,0.5,0,0,0,1",
        "\n  \nname , x,y,z,dx,dy,dz\n\n  # indented comment\na, 0.5 ,0,0,0,1,0\n\t\nb,0,0.5,0,0,0,1",
        "\"name\",\"x\",y,z,dx,dy,dz\n\"a\",\"0.5\",0,0,0,1,0\n\" b \",0, \"0.5\" ,0,0,0,1\n",
    ] {
        let t = parse_layout(text.as_bytes(), "L.csv").unwrap_or_else(|e| panic!("{text:?}: {e}"));
        assert_eq!(t, reference, "{text:?}");
        let t = parse_layout(Trickle(text.as_bytes()), "L.csv").unwrap();
        assert_eq!(t, reference, "{text:?} one byte at a time");
    }
}

#[test]
fn line_numbers_count_every_kind_of_line_end() {
    for (text, line) in [
        ("name,x,y,z,dx,dy,dz\r\n\r\n# c\r\na,0,0,0,0,0,0\r\n", 4),
        ("name,x,y,z,dx,dy,dz\r\ra,0,0,0,0,0,0", 3),
        ("\u{feff}# c\n\nname,x,y,z,dx,dy,dz\n\ra,0,0,0,0,0,0\n", 5),
    ] {
        let want = format!("L.csv, line {line}, column 'dx':");
        let e = layout_err(text);
        assert!(e.starts_with(&want), "{text:?}: {e}");
        let e = parse_layout(Trickle(text.as_bytes()), "L.csv")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with(&want), "{text:?} one byte at a time: {e}");
    }
}

#[test]
fn bytes_that_are_not_utf8_are_named() {
    let e = parse_layout(&b"name,x,y,z,dx,dy,dz\n\xff,0,0,0,1,0,0\n"[..], "L.csv")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "L.csv, line 2, column 'name': the cell is not valid UTF-8"
    );
    let e = parse_layout(&b"name,x,y,z,dx,dy,\xfe\n"[..], "L.csv")
        .unwrap_err()
        .to_string();
    assert_eq!(e, "L.csv, line 1: header column 7 is not valid UTF-8");
    let e = parse_layout(&b"name,x,y,z,dx,dy,dz\na,0,\xff1,0,1,0,0\n"[..], "L.csv")
        .unwrap_err()
        .to_string();
    assert_eq!(e, "L.csv, line 2, column 'y': '\u{fffd}1' is not a number");
}

proptest! {
    /// Whatever the line ends and the piece sizes, a data file reads the same values.
    #[test]
    fn pieces_and_line_ends_do_not_change_what_is_read(
        rows in prop::collection::vec((-1e3..1e3f64, -1e3..1e3f64), 1..20),
        ends in prop::collection::vec(0usize..3, 21),
    ) {
        let layout = Layout::new(vec![
            Sensor::new("a", Vec3::x(), Vec3::y()).unwrap(),
            Sensor::new("b", Vec3::y(), Vec3::z()).unwrap(),
        ])
        .unwrap();
        let end = |k: usize| ["\n", "\r\n", "\r"][ends[k]];
        let mut text = format!("t,b,a{}", end(0));
        for (i, (a, b)) in rows.iter().enumerate() {
            text.push_str(&format!("{i},{b},{a}{}", end(i + 1)));
        }
        let read = |src: &mut dyn Read| {
            let mut r = DataReader::new(src, "D.csv", &layout, DataMatch::default()).unwrap();
            let mut out = Vec::new();
            let mut row = [0.0; 2];
            while let Some(t) = r.next_into(&mut row).unwrap() {
                out.push((t, row[0], row[1]));
            }
            out
        };
        let whole = read(&mut text.as_bytes());
        let trickled = read(&mut Trickle(text.as_bytes()));
        prop_assert_eq!(&whole, &trickled);
        let want: Vec<(f64, f64, f64)> =
            rows.iter().enumerate().map(|(i, &(a, b))| (i as f64, a, b)).collect();
        prop_assert_eq!(whole, want);
    }

    /// A name of any printable characters but the refused ones survives write and read.
    #[test]
    fn allowed_names_round_trip(names in prop::collection::hash_set("[a-zA-Z0-9_. ()/+-]{0,6}[a-zA-Z0-9_.()/+-]", 1..6)) {
        let names: Vec<String> = names.into_iter().filter(|n| n != "t" && !n.starts_with(' ')).collect();
        prop_assume!(!names.is_empty());
        let layout = Layout::new(
            names.iter().map(|n| Sensor::new(n.as_str(), Vec3::x(), Vec3::y()).unwrap()).collect(),
        )
        .unwrap();
        let mut buf = Vec::new();
        write_layout(&mut buf, &layout, false, None).unwrap();
        let back = parse_layout(buf.as_slice(), "mem").unwrap();
        prop_assert_eq!(back.layout, layout);
    }
}
