//! What a user's own logger or spreadsheet writes: other separators, a decimal comma, units in
//! the column names, another letter case, a separator at the end of each line. Every such file
//! is refused with one sentence that names the file and line and says what gyrofree reads
//! instead; none is read into other numbers (a decimal comma read as two columns, a unit
//! dropping a column).

use crate::err_layout as layout_err;
use formats::{DataMatch, DataReader, MotionReader, foreign_separator, similar_column};
use kinematics::{Layout, Sensor, Vec3};

fn layout2() -> Layout {
    Layout::new(vec![
        Sensor::new("a1", Vec3::new(0.1, 0.0, 0.0), Vec3::new(0.0, 1.0, 0.0)).unwrap(),
        Sensor::new("a2", Vec3::new(0.0, 0.1, 0.0), Vec3::new(0.0, 0.0, 1.0)).unwrap(),
    ])
    .unwrap()
}

/// The first error of reading `text` as a data file of [`layout2`] to its end.
fn data_err(text: &str) -> String {
    let mut row = [0.0; 2];
    match DataReader::new(text.as_bytes(), "D.csv", &layout2(), DataMatch::default()) {
        Err(e) => e.to_string(),
        Ok(mut r) => loop {
            match r.next_into(&mut row) {
                Err(e) => break e.to_string(),
                Ok(None) => panic!("no error in {text:?}"),
                Ok(Some(_)) => {}
            }
        },
    }
}

#[test]
fn semicolons_and_tabs_are_named_in_the_header() {
    for (text, sep) in [
        ("t;a1;a2\n0;1;2\n", "';'"),
        ("t;a1;a2\n0,001;1,5;2\n", "';'"), // with a decimal comma
        ("t\ta1\ta2\n0\t1\t2\n", "tabs"),
    ] {
        let e = data_err(text);
        assert!(
            e.starts_with("D.csv, line 1: the header '"),
            "{text:?}: {e}"
        );
        assert!(
            e.contains(&format!("is one column whose names are separated by {sep}")),
            "{e}"
        );
        assert!(e.contains("export with ',' as the separator"), "{e}");
    }
    let e = layout_err("# from the rig\nname;x;y;z;dx;dy;dz\na;0;0;0;1;0;0\n");
    assert!(
        e.starts_with("L.csv, line 2: the header 'name;x;y;z;dx;dy;dz' is one column"),
        "{e}"
    );
    let motion = "t;accel_x\n0;1\n";
    let e = MotionReader::new(motion.as_bytes(), "M.csv")
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("separated by ';'"), "{e}");
    // Quoted names with semicolons between them.
    let e = data_err("\"t\";\"a1\";\"a2\"\n0;1;2\n");
    assert!(e.contains("a ';' or tab after the closing quote"), "{e}");
    // A comma header over semicolon rows.
    assert_eq!(
        data_err("t,a1,a2\n0;1;2\n"),
        "D.csv, line 2: 1 fields where the header has 3 (the fields seem separated by ';': \
         gyrofree reads comma-separated files)"
    );
}

#[test]
fn a_decimal_comma_in_quotes_is_not_a_number() {
    assert_eq!(
        data_err("t,a1,a2\n0,1,2\n0.001,\"0,125\",2\n"),
        "D.csv, line 3, column 'a1': '0,125' is not a number: gyrofree reads '.' as the decimal \
         point and no thousands separator"
    );
    assert!(data_err("t,a1,a2\n\"1,000.5\",1,2\n").contains("no thousands separator"));
    assert!(layout_err("name,x,y,z,dx,dy,dz\na,\"0,1\",0,0,1,0,0\n").contains("decimal point"));
}

#[test]
fn a_separator_at_the_end_of_each_line_is_named() {
    assert_eq!(
        data_err("t,a1,a2,\n0,1,2,\n"),
        "D.csv, line 1: header column 4 has no name (a separator at the end of the line?)"
    );
    assert_eq!(
        data_err("t,a1,a2\n0,1,2,\n"),
        "D.csv, line 2: 4 fields where the header has 3 (a separator at the end of the line?)"
    );
    assert_eq!(
        data_err("t,a1,a2\n0,1,2 , \n"),
        "D.csv, line 2: 4 fields where the header has 3 (a separator at the end of the line?)"
    );
    // Not at the end: no guess.
    assert_eq!(
        data_err("t,a1,a2\n0,1,2,3\n"),
        "D.csv, line 2: 4 fields where the header has 3"
    );
    assert_eq!(
        data_err("t,,a1,a2\n"),
        "D.csv, line 1: header column 2 has no name"
    );
}

#[test]
fn units_and_letter_case_in_names_are_pointed_at_never_taken() {
    assert_eq!(
        data_err("t (s),a1,a2\n0,1,2\n"),
        "D.csv: the sensor-data file has no column 't' (header: t (s),a1,a2); column 't (s)' \
         looks like it: name the column exactly 't', with the times in seconds"
    );
    // Milliseconds are not converted: the column is refused like any other unit.
    assert!(data_err("t [ms],a1,a2\n0,1,2\n").contains("column 't [ms]' looks like it"));
    assert!(data_err("T,a1,a2\n0,1,2\n").contains("column 'T' looks like it"));
    assert_eq!(
        data_err("t,a1 [m/s^2],a2\n0,1,2\n"),
        "D.csv: no column for layout sensor 'a1' (column 'a1 [m/s^2]' looks like it: name the \
         column exactly 'a1', with the values in m/s²)"
    );
    assert!(
        data_err("t,A1,A2\n0,1,2\n").starts_with(
            "D.csv: no column for layout sensors 'a1', 'a2' (column 'A1' looks like it"
        )
    );
    assert!(
        layout_err("name,x [m],y,z,dx,dy,dz\na,0,0,0,1,0,0\n").ends_with(
            "column 'x [m]' looks like it: name the column exactly 'x', with the values in metres"
        )
    );
    assert!(
        layout_err("NAME,X,Y,Z,DX,DY,DZ\na,0,0,0,1,0,0\n")
            .ends_with("column 'NAME' looks like it: name the column exactly 'name'")
    );
    // Nothing alike: the plain message.
    assert_eq!(
        data_err("time,a1,a2\n0,1,2\n"),
        "D.csv: the sensor-data file has no column 't' (header: time,a1,a2)"
    );
}

#[test]
fn the_helpers_decide_only_on_clear_cases() {
    let h = |names: &[&str]| names.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    assert_eq!(similar_column(&h(&["t (s)", "a"]), "t"), Some("t (s)"));
    assert_eq!(similar_column(&h(&["tt", "a"]), "t"), None);
    assert_eq!(similar_column(&h(&["t", "a"]), "t"), None); // the exact name is no hint
    assert_eq!(similar_column(&h(&["(s)"]), "t"), None);
    assert_eq!(foreign_separator(b"t;a;b"), Some("';'"));
    assert_eq!(foreign_separator(b"t\ta"), Some("tabs"));
    assert_eq!(foreign_separator(b"t,a;b"), None);
    assert_eq!(foreign_separator(b"t a"), None);
}

#[test]
fn the_first_interval_is_reported_for_a_milliseconds_check() {
    let mut r = DataReader::new(
        "t,a1,a2\n0,1,2\n1,1,2\n3,1,2\n".as_bytes(),
        "D.csv",
        &layout2(),
        DataMatch::default(),
    )
    .unwrap();
    let mut row = [0.0; 2];
    assert_eq!(r.first_interval(), None);
    r.next_into(&mut row).unwrap();
    assert_eq!((r.first_interval(), r.samples()), (None, 1));
    r.next_into(&mut row).unwrap();
    r.next_into(&mut row).unwrap();
    assert_eq!((r.first_interval(), r.samples()), (Some(1.0), 3));
}
