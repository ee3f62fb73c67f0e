//! Unit tests of the `--set` grammar, the grid and the document.

use super::*;

#[test]
fn paths_parse_keys_and_zero_based_indices() {
    let s = parse_set("sensors[2].R[0][0]=0.5,1").unwrap();
    assert_eq!(
        s.segs,
        vec![
            Seg::Key("sensors".into()),
            Seg::Index(2),
            Seg::Key("R".into()),
            Seg::Index(0),
            Seg::Index(0)
        ]
    );
    assert_eq!(s.values, vec![Num::Float(0.5), Num::Int(1)]);
    assert!(parse_set("schedule.window").is_err());
    assert!(parse_set("sensors[x].R=1").is_err());
    assert!(parse_set("sensors[1.R=1").is_err());
    assert!(parse_set("a..b=1").is_err());
    assert!(parse_set("schedule.window=1,,2").is_err());
    assert!(parse_set("schedule.window=abc").is_err());
}

#[test]
fn ranges_are_inclusive_and_rounded_to_the_written_decimals() {
    assert_eq!(
        parse_set("w=1:8:1").unwrap().values,
        (1..=8).map(Num::Int).collect::<Vec<_>>()
    );
    let v = parse_set("p=0:0.5:0.1").unwrap().values;
    assert_eq!(
        v,
        [0.0, 0.1, 0.2, 0.3, 0.4, 0.5].map(Num::Float).to_vec(),
        "0.3, not 0.30000000000000004"
    );
    assert_eq!(
        parse_set("w=8:2:-3").unwrap().values,
        vec![Num::Int(8), Num::Int(5), Num::Int(2)]
    );
    assert!(parse_set("w=1:8:0").is_err());
    assert!(parse_set("w=1:8:-1").is_err());
    assert!(parse_set("w=1:8").is_err());
}

#[test]
fn integer_ranges_are_exact_to_the_ends_of_i64() {
    // Found writing the sweep_set fuzz target's range oracle (see
    // fuzz/README.md): the count was computed in f64, so these
    // overflowed i64 (a panic) or gave values past hi.
    let max = i64::MAX;
    assert_eq!(
        parse_set(&format!("s={}:{max}:{max}", i64::MIN))
            .unwrap()
            .values,
        vec![Num::Int(i64::MIN), Num::Int(-1), Num::Int(max - 1)]
    );
    let v = parse_set(&format!("s={}:{max}:100", max - 807))
        .unwrap()
        .values;
    assert_eq!(v.len(), 9);
    assert_eq!(v[8], Num::Int(max - 7));
    assert!(parse_set(&format!("s={max}:{}:1", max - 5)).is_err());
    assert!(
        parse_set(&format!("s={}:{max}:1", i64::MIN)).is_err(),
        "2^64 values"
    );
}

#[test]
fn messages_escape_control_characters() {
    // Found by fuzzing (sweep_set): a carriage return in the argument
    // split the error message.
    for arg in [
        "sch\redule.window=1",
        "w=1\r2",
        "w\u{2028}x=1",
        "a[\r]=1",
        "w=1:2:1\rx",
    ] {
        let e = parse_set(arg).unwrap_err();
        assert!(
            !e.contains(['\n', '\r', '\u{2028}', '\u{2029}', '\u{85}']),
            "{e:?}"
        );
        assert!(e.starts_with("--set "), "{e:?}");
    }
    assert!(parse_set("sch\redule.window=1")
        .unwrap_err()
        .contains("sch\\redule"));
    assert!(!parse_shard("1\rx/2").unwrap_err().contains('\r'));
}

#[test]
fn grid_varies_the_last_set_fastest() {
    let sets = vec![
        parse_set("a=1,2").unwrap(),
        parse_set("b=10,20,30").unwrap(),
    ];
    let all: Vec<Vec<Num>> = (0..6).map(|p| grid_values(&sets, p)).collect();
    assert_eq!(all[0], vec![Num::Int(1), Num::Int(10)]);
    assert_eq!(all[2], vec![Num::Int(1), Num::Int(30)]);
    assert_eq!(all[3], vec![Num::Int(2), Num::Int(10)]);
}

#[test]
fn assign_names_the_path_in_errors() {
    let mut doc: toml::Value =
        toml::from_str("[[sensors]]\nR = [[2.0]]\n[schedule]\nwindow = 5\n").unwrap();
    let e = assign(
        &mut doc,
        &parse_set("sensors[9].R[0][0]=1").unwrap(),
        Num::Int(1),
    )
    .unwrap_err();
    assert_eq!(e, "no sensors[9] (sensors has 1 entry; paths count from 0)");
    let e = assign(&mut doc, &parse_set("sensors[0].R=1").unwrap(), Num::Int(1)).unwrap_err();
    assert!(e.starts_with("sensors[0].R is a list"), "{e}");
    let e = assign(
        &mut doc,
        &parse_set("schedule.window=2.5").unwrap(),
        Num::Float(2.5),
    )
    .unwrap_err();
    assert_eq!(e, "schedule.window is an integer; 2.5 is not");
    assign(
        &mut doc,
        &parse_set("sensors[0].R[0][0]=3").unwrap(),
        Num::Int(3),
    )
    .unwrap();
    assert_eq!(
        doc["sensors"][0]["R"][0][0],
        toml::Value::Float(3.0),
        "an int into a float field stays a float"
    );
    assign(
        &mut doc,
        &parse_set("simulation.seed=7").unwrap(),
        Num::Int(7),
    )
    .unwrap();
    assert_eq!(
        doc["simulation"]["seed"],
        toml::Value::Integer(7),
        "missing tables and keys are created"
    );
}

#[test]
fn shards_partition_the_grid() {
    assert_eq!(parse_shard("3/8"), Ok((3, 8)));
    for bad in ["0/3", "4/3", "3", "a/b", "1/0"] {
        assert!(parse_shard(bad).is_err(), "{bad}");
    }
}

#[test]
fn csv_quotes_fields_with_commas_and_quotes() {
    assert_eq!(csv_field(&json!("a, \"b\"")), "\"a, \"\"b\"\"\"");
    assert_eq!(csv_field(&json!([1, 2])), "1 2");
    assert_eq!(csv_field(&Value::Null), "");
}
