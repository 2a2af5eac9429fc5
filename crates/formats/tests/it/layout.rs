//! The optional layout columns of real arrays (`unit`, `delay`, `clock_period`, `clock_beat`,
//! `clock_phase`): read, checked and written back bit-exactly.

use crate::err_layout as err;
use formats::{LayoutTable, parse_layout, write_layout_table};
use kinematics::{Layout, Sensor, Vec3};
use proptest::prelude::*;

#[test]
fn unit_delay_and_clock_columns_are_read_in_any_order() {
    let text = "name,clock_phase,x,y,z,unit,dx,dy,dz,delay,clock_period,clock_beat\n\
                ax,0.25,0.1,0,0,imu0,1,0,0,-1.5e-3,1e-3,0.016\n\
                ay,0.25,0.1,0,0,imu0,0,1,0,-1.5e-3,1e-3,0.016\n\
                b,0.5,0,0.2,0,,0,0,1,0,1.1e-3,-0.02\n";
    let t = parse_layout(text.as_bytes(), "L.csv").unwrap();
    assert_eq!(t.layout.len(), 3);
    assert_eq!(
        t.unit,
        Some(vec!["imu0".to_owned(), "imu0".to_owned(), String::new()])
    );
    assert_eq!(t.delay, Some(vec![-1.5e-3, -1.5e-3, 0.0]));
    assert_eq!(t.clock_period, Some(vec![1e-3, 1e-3, 1.1e-3]));
    assert_eq!(t.clock_beat, Some(vec![0.016, 0.016, -0.02]));
    assert_eq!(t.clock_phase, Some(vec![0.25, 0.25, 0.5]));
    assert_eq!(t.noise, None);
}

#[test]
fn absent_columns_are_none() {
    let t = parse_layout("name,x,y,z,dx,dy,dz\na,0,0,0,1,0,0\n".as_bytes(), "L.csv").unwrap();
    assert_eq!(t, LayoutTable::new(t.layout.clone()));
}

#[test]
fn bad_clock_and_delay_cells_name_line_and_column() {
    let h = "name,x,y,z,dx,dy,dz,clock_period,delay\n";
    assert_eq!(
        err(&format!("{h}a,0,0,0,1,0,0,1e-3,0\nb,0,0,0,0,1,0,0,0\n")),
        "L.csv, line 3, column 'clock_period': the clock_period 0 is not positive"
    );
    assert_eq!(
        err(&format!("{h}a,0,0,0,1,0,0,1e-3,nan\n")),
        "L.csv, line 2, column 'delay': 'nan' is not a finite number"
    );
    assert_eq!(
        err(&format!("{h}a,0,0,0,1,0,0,,0\n")),
        "L.csv, line 2, column 'clock_period': the cell is empty"
    );
}

#[test]
fn writer_refuses_a_column_of_the_wrong_length() {
    let layout = Layout::new(vec![Sensor::new("a", Vec3::x(), Vec3::y()).unwrap()]).unwrap();
    let mut t = LayoutTable::new(layout);
    t.delay = Some(vec![0.0, 1.0]);
    let mut buf = Vec::new();
    let e = write_layout_table(&mut buf, &t, false).unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
    assert!(buf.is_empty(), "nothing written before the refusal");
}

/// One generated sensor row: position x, delay, beat-like value, a positive value, beat, phase,
/// unit label index.
type Row = (f64, f64, f64, f64, f64, f64, usize);

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e3..1e3f64,
        any::<f64>().prop_filter("finite", |x| x.is_finite())
    ]
}

proptest! {
    // Directions are axes: re-normalising a unit vector that is not exactly representable
    // may move its last bit, which is the direction's business, not the columns'.
    /// Every optional column survives write then read bit for bit, with or without each column.
    #[test]
    fn optional_columns_round_trip_exactly(
        rows in prop::collection::vec(
            (finite(), finite(), finite(), 1e-9..1e3f64, finite(), finite(), 0usize..3),
            1..6,
        ),
        present in prop::collection::vec(any::<bool>(), 6),
    ) {
        let sensors = rows
            .iter()
            .enumerate()
            .map(|(i, r)| {
                Sensor::new(format!("s{i}"), Vec3::new(r.0, 0.5, -0.25), Vec3::y())
                    .unwrap()
            })
            .collect();
        let mut t = LayoutTable::new(Layout::new(sensors).unwrap());
        let col = |k: usize, f: &dyn Fn(&Row) -> f64| {
            present[k].then(|| rows.iter().map(f).collect::<Vec<_>>())
        };
        t.noise = col(0, &|r| r.3);
        t.delay = col(1, &|r| r.1);
        t.clock_period = col(2, &|r| r.3);
        t.clock_beat = col(3, &|r| r.4);
        t.clock_phase = col(4, &|r| r.5);
        t.unit = present[5].then(|| {
            rows.iter().map(|r| ["", "imu0", "triad 7"][r.6].to_owned()).collect()
        });
        let mut buf = Vec::new();
        write_layout_table(&mut buf, &t, false).unwrap();
        let back = parse_layout(buf.as_slice(), "mem").unwrap();
        let bits = |v: &Option<Vec<f64>>| v.as_ref().map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        prop_assert_eq!(&back.layout, &t.layout);
        prop_assert_eq!(&back.unit, &t.unit);
        for (a, b) in [
            (&back.noise, &t.noise),
            (&back.delay, &t.delay),
            (&back.clock_period, &t.clock_period),
            (&back.clock_beat, &t.clock_beat),
            (&back.clock_phase, &t.clock_phase),
        ] {
            prop_assert_eq!(bits(a), bits(b));
        }
    }
}
