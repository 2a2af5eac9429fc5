//! File formats: round trips, matching by name, and errors that name file, line and column.

mod exporters;
mod layout;
mod robust;

use formats::{
    DataMatch, DataReader, DataWriter, MotionReader, MotionWriter, fmt_f64, format_motion_row,
    parse_layout, parse_profile, write_layout,
};
use kinematics::{Layout, Motion, Sensor, Vec3};
use proptest::prelude::*;
use simgen::{Component, Integrator};

fn err_layout(text: &str) -> String {
    parse_layout(text.as_bytes(), "L.csv")
        .unwrap_err()
        .to_string()
}

#[test]
fn layout_with_comments_optional_columns_any_order() {
    let text = "# array of the test rig\n# second comment\nx,name,dz,dy,dx,y,z,scale,bias,noise\n\
                0.1,a,0,2,0,0,0,1.01,0.05,0.002\n0,b,1,0,0,0.2,0,1,0,0.003\n";
    let t = parse_layout(text.as_bytes(), "L.csv").unwrap();
    let a = &t.layout.sensors()[0];
    assert_eq!(a.name(), "a");
    assert_eq!(a.position(), Vec3::new(0.1, 0.0, 0.0));
    assert_eq!(a.direction(), Vec3::y());
    assert_eq!((a.bias(), a.scale()), (0.05, 1.01));
    assert_eq!(t.noise, Some(vec![0.002, 0.003]));
}

#[test]
fn layout_errors_name_file_line_and_column() {
    let h = "name,x,y,z,dx,dy,dz\n";
    assert_eq!(
        err_layout(&format!("{h}a,0,0,0,1,0,0\nb,0,0,0,0,0,0\n")),
        "L.csv, line 3, column 'dx': the direction (0, 0, 0) has zero length"
    );
    assert_eq!(
        err_layout(&format!("{h}a,0,0,0,1,0,0\na,0,0,0,1,0,0\n")),
        "L.csv, line 3, column 'name': duplicate sensor name 'a' (first on line 2)"
    );
    assert_eq!(
        err_layout(&format!("{h}a,0,NaN,0,1,0,0\n")),
        "L.csv, line 2, column 'y': 'NaN' is not a finite number"
    );
    assert_eq!(
        err_layout(&format!("{h}a,0,,0,1,0,0\n")),
        "L.csv, line 2, column 'y': the cell is empty"
    );
    assert!(err_layout("name,x,y,z,dx,dy\na,0,0,0,1,0\n").contains("no column 'dz'"));
    assert!(err_layout("name,x,y,z,dx,dy,dz,colour\n").contains("unknown layout column 'colour'"));
    assert_eq!(err_layout(h), "L.csv: the layout has no sensors");
    assert!(err_layout("name,x,y,z,dx,dy,dz,scale\na,0,0,0,1,0,0,0\n").contains("column 'scale'"));
    assert!(err_layout("name,x,x,z,dx,dy,dz\n").contains("column 'x' twice"));
    assert_eq!(
        err_layout(&format!("{h}a,0,0,0,1,0\n")),
        "L.csv, line 2: 6 fields where the header has 7"
    );
}

#[test]
fn layout_round_trip_is_exact() {
    let s = vec![
        Sensor::with_errors(
            "p",
            Vec3::new(0.1, -0.2, 1e-7),
            Vec3::new(1.0, 2.0, 3.0),
            0.05,
            1.01,
        )
        .unwrap(),
        Sensor::new("q", Vec3::new(1.0 / 3.0, 0.0, 2.5e-5), Vec3::z()).unwrap(),
    ];
    let layout = Layout::new(s).unwrap();
    let mut buf = Vec::new();
    write_layout(&mut buf, &layout, false, Some(&[0.01, 0.02])).unwrap();
    let back = parse_layout(buf.as_slice(), "mem").unwrap();
    assert_eq!(back.layout, layout);
    assert_eq!(back.noise, Some(vec![0.01, 0.02]));
}

fn layout2() -> Layout {
    Layout::new(vec![
        Sensor::new("a", Vec3::x(), Vec3::y()).unwrap(),
        Sensor::new("b", Vec3::y(), Vec3::z()).unwrap(),
    ])
    .unwrap()
}

#[test]
fn data_columns_match_by_name() {
    let text = "# t in s\nb,t,a\n2,0,1\n4,0.5,3\n";
    let mut r =
        DataReader::new(text.as_bytes(), "D.csv", &layout2(), DataMatch::default()).unwrap();
    let mut row = [0.0; 2];
    assert_eq!(r.next_into(&mut row).unwrap(), Some(0.0));
    assert_eq!(row, [1.0, 2.0]);
    assert_eq!(r.next_into(&mut row).unwrap(), Some(0.5));
    assert_eq!(row, [3.0, 4.0]);
    assert_eq!(r.next_into(&mut row).unwrap(), None);
}

fn data_err(text: &str, m: DataMatch) -> String {
    let mut row = [0.0; 2];
    match DataReader::new(text.as_bytes(), "D.csv", &layout2(), m) {
        Err(e) => e.to_string(),
        Ok(mut r) => loop {
            match r.next_into(&mut row) {
                Err(e) => break e.to_string(),
                Ok(None) => panic!("no error in {text}"),
                Ok(Some(_)) => {}
            }
        },
    }
}

#[test]
fn data_errors() {
    let m = DataMatch::default();
    assert_eq!(
        data_err("t,a\n0,1\n", m),
        "D.csv: no column for layout sensor 'b'"
    );
    assert_eq!(
        data_err("t,a,b,c\n0,1,2,3\n", m),
        "D.csv: column 'c' names no sensor of the layout"
    );
    assert_eq!(
        data_err("t,a,b\n0,1,2\n0,1,2\n", m),
        "D.csv, line 3, column 't': time 0 does not increase (previous 0)"
    );
    assert_eq!(
        data_err("t,a,b\n0,1,inf\n", m),
        "D.csv, line 2, column 'b': 'inf' is not a finite number"
    );
    assert_eq!(
        data_err("a,b\n1,2\n", m),
        "D.csv: the sensor-data file has no column 't' (header: a,b)"
    );
    assert_eq!(data_err("t,a,b\n", m), "D.csv: the file has no samples");
    // With the flag, an extra column is ignored.
    let mut r = DataReader::new(
        "t,a,c,b\n0,1,9,2\n".as_bytes(),
        "D.csv",
        &layout2(),
        DataMatch { allow_extra: true },
    )
    .unwrap();
    let mut row = [0.0; 2];
    r.next_into(&mut row).unwrap();
    assert_eq!(row, [1.0, 2.0]);
}

#[test]
fn data_and_motion_round_trip_bit_exact() {
    let mut buf = Vec::new();
    let mut w = DataWriter::new(&mut buf, ["a", "b"]).unwrap();
    let rows = [[1.0 / 3.0, -2e-300], [f64::MAX, 5e-324]];
    w.write(0.0, &rows[0]).unwrap();
    w.write(1e-3, &rows[1]).unwrap();
    w.finish().unwrap();
    let mut r = DataReader::new(buf.as_slice(), "mem", &layout2(), DataMatch::default()).unwrap();
    let mut row = [0.0; 2];
    r.next_into(&mut row).unwrap();
    assert_eq!(row, rows[0]);
    assert_eq!(r.next_into(&mut row).unwrap(), Some(1e-3));
    assert_eq!(row, rows[1]);

    let m = Motion::new(
        Vec3::new(0.1, 0.2, 0.3),
        Vec3::new(-1.0, 1e-9, 7.0),
        Vec3::new(1.0, 2.0, 3.0),
    );
    let mut buf = Vec::new();
    let mut w = MotionWriter::new(&mut buf, &["branches", "separation"]).unwrap();
    w.write(0.25, &m, &[2.0, f64::INFINITY]).unwrap();
    w.finish().unwrap();
    let text = String::from_utf8(buf.clone()).unwrap();
    assert!(text.starts_with("t,accel_x,"));
    assert!(
        text.lines()
            .next()
            .unwrap()
            .ends_with("ang_rate_z,branches,separation")
    );
    let mut r = MotionReader::new(buf.as_slice(), "mem").unwrap();
    assert_eq!(r.next_sample().unwrap(), Some((0.25, m)));
    assert_eq!(r.next_sample().unwrap(), None);
}

#[test]
fn rows_formatted_elsewhere_are_the_bytes_written_row_by_row() {
    // Rows alternate between `write` and `write_formatted` (as the pipeline's two threads
    // share them), across several of the writer's 64 KiB blocks: the bytes equal those of
    // writing every row with `write`.
    let row = |k: usize| {
        let x = k as f64;
        (
            x * 1e-3,
            Motion::new(
                Vec3::new(x.sin(), 1.0 / (x + 0.5), -x * 1e5),
                Vec3::new(x.cos() * 1e-7, x.sqrt(), 2.0f64.powi(k as i32 % 60)),
                Vec3::new(-x, x * 3.3e-300, 0.1 * x),
            ),
            [x.ln_1p(), f64::from(k as u32 % 3)],
        )
    };
    let mut plain = Vec::new();
    let mut w = MotionWriter::new(&mut plain, &["a", "b"]).unwrap();
    for k in 0..5000 {
        let (t, m, d) = row(k);
        w.write(t, &m, &d).unwrap();
    }
    w.finish().unwrap();
    let mut mixed = Vec::new();
    let mut w = MotionWriter::new(&mut mixed, &["a", "b"]).unwrap();
    assert_eq!(w.extra(), 2);
    let mut text = Vec::new();
    for block in 0..50 {
        for k in block * 100..(block + 1) * 100 {
            let (t, m, d) = row(k);
            if block % 3 == 1 {
                format_motion_row(&mut text, t, &m, &d);
            } else {
                w.write(t, &m, &d).unwrap();
            }
        }
        w.write_formatted(&text).unwrap();
        text.clear();
    }
    w.finish().unwrap();
    assert!(plain.len() > 3 * 65536);
    assert!(plain == mixed, "the bytes differ");
}

#[test]
fn profile_tables_and_coefficients() {
    let p = parse_profile(
        "samples = 20\ndt = 0.5\ninitial_rate = [0, 0, 1]\nintegrator = \"cubic\"\n\
         [accel_x]\nkind = \"sines\"\nterms = [{ amplitude = 2.0, frequency = 1.5 }]\n\
         [ang_accel_z]\nkind = \"steps\"\nsteps = [{ t = 1.0, value = 3.0 }]\n",
        "P.toml",
    )
    .unwrap();
    assert_eq!(p.options.samples, 20);
    assert_eq!(p.options.dt, 0.5);
    assert_eq!(p.options.integrator, Integrator::Cubic);
    assert_eq!(p.options.initial_rate, Vec3::z());
    assert!(matches!(p.profile.components[0], Component::Sines { .. }));
    assert_eq!(p.profile.components[1], Component::Zero);
    assert!(p.given.samples && p.given.dt && p.given.initial_rate);

    let rows: Vec<String> = simgen::PAPER_COEFFICIENTS
        .iter()
        .map(|r| format!("[{}]", r.map(|x| x.to_string()).join(", ")))
        .collect();
    let text = format!("coefficients = [{}]\n", rows.join(",\n"));
    let p = parse_profile(&text, "P.toml").unwrap();
    assert_eq!(p.profile, simgen::MotionProfile::paper());
    assert!(!p.given.samples);
}

#[test]
fn profile_errors_name_the_line() {
    let e = |t: &str| parse_profile(t, "P.toml").unwrap_err().to_string();
    assert!(e("samples = 5\n[accel_x]\nkind = \"wobble\"\n").starts_with("P.toml, line 3"));
    assert!(e("sample = 5\n[accel_x]\nkind = \"zero\"\n").starts_with("P.toml, line 1"));
    assert!(e("samples = 0\n[accel_x]\nkind = \"zero\"\n").contains("at least 1"));
    assert!(e("dt = 5\n").contains("names no component"));
    assert!(e("coefficients = [[1,2,3]]\n").contains("6 rows of 8"));
    assert!(
        e("[ang_accel_x]\nkind = \"steps\"\nsteps = [{t = 2, value = 1}, {t = 1, value = 0}]\n")
            .contains("strictly increasing")
    );
}

proptest! {
    #[test]
    fn fmt_f64_round_trips(x in any::<f64>().prop_filter("finite", |x| x.is_finite())) {
        prop_assert_eq!(fmt_f64(x).parse::<f64>().unwrap().to_bits(), x.to_bits());
    }
}
