//! Fuzz target `feeder`: the path from feeder data to the scenario text
//! `gridpoll feeder` writes — `parse_buses`, `parse_lines`, `Feeder::new`,
//! `build_model`, `scenario_toml` — and whether gridpoll accepts what it wrote.
//!
//! Input: UTF-8 text in three parts separated by lines `%%`: the buses CSV,
//! the lines CSV, and options as `key=value` lines (the `FeederOptions`
//! field names; `der_buses=12,18`, `sensors=6:0.001,18:0.005`; a value that
//! does not parse leaves the default).
//!
//! What it checks:
//! - nothing panics or runs away;
//! - every error is one line, and a CSV error names its file;
//! - a scenario the feeder writes is one `Scenario::parse` accepts, with one
//!   state per non-slack bus, one input per DER, one sensor per meter and the
//!   horizon, runs and seed asked for (the CLI re-parses the text too, but
//!   a refusal there is a feeder option that should have been refused first).
//!
//! Feeders are capped at 40 buses and 80 branches (the model is dense:
//! eigen-decompositions and a Newton power flow of that size).

#![no_main]

use gridpoll::feeder::{self, Feeder, FeederOptions, SensorSpec};
use gridpoll::scenario::Scenario;
use libfuzzer_sys::fuzz_target;

const MAX_BUSES: usize = 40;
const MAX_BRANCHES: usize = 80;

fn one_line(msg: &str) {
    assert!(
        !msg.contains(['\n', '\r', '\u{2028}', '\u{2029}', '\u{85}']),
        "message must be one line: {msg:?}"
    );
}

fn options(text: &str) -> FeederOptions {
    let mut o = FeederOptions::default();
    for line in text.lines() {
        let Some((k, v)) = line.split_once('=') else {
            continue;
        };
        let v = v.trim();
        macro_rules! set {
            ($($f:ident),*) => {
                match k.trim() {
                    $(stringify!($f) => {
                        if let Ok(x) = v.parse() {
                            o.$f = x;
                        }
                    })*
                    "der_buses" => {
                        if let Ok(b) = v.split(',').map(|b| b.trim().parse()).collect() {
                            o.der_buses = b;
                        }
                    }
                    "sensors" => {
                        let parsed: Option<Vec<SensorSpec>> = v
                            .split(',')
                            .map(|s| {
                                let (b, n) = s.split_once(':')?;
                                Some(SensorSpec {
                                    bus: b.trim().parse().ok()?,
                                    noise_std_pu: n.trim().parse().ok()?,
                                })
                            })
                            .collect();
                        if let Some(s) = parsed {
                            o.sensors = s;
                        }
                    }
                    _ => {}
                }
            };
        }
        set!(
            base_kv,
            base_mva,
            der_step_mvar,
            voltage_unit_pu,
            a_self,
            a_coupling,
            load_fluctuation,
            noise_floor_std_pu,
            load_step,
            deviation_weight,
            der_cost,
            horizon,
            window,
            slots_per_step,
            runs,
            seed
        );
    }
    o
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut parts = text.splitn(3, "\n%%\n");
    let (bus_text, line_text) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let opts = options(parts.next().unwrap_or(""));
    let buses = match feeder::parse_buses(bus_text, "buses.csv") {
        Ok(b) => b,
        Err(e) => {
            let m = e.to_string();
            one_line(&m);
            assert!(m.starts_with("buses.csv"), "{m:?}");
            return;
        }
    };
    let branches = match feeder::parse_lines(line_text, "lines.csv") {
        Ok(b) => b,
        Err(e) => {
            let m = e.to_string();
            one_line(&m);
            assert!(m.starts_with("lines.csv"), "{m:?}");
            return;
        }
    };
    if buses.len() > MAX_BUSES || branches.len() > MAX_BRANCHES {
        return;
    }
    let f = match Feeder::new(
        &buses,
        &branches,
        opts.base_kv,
        opts.base_mva,
        "buses.csv",
        "lines.csv",
    ) {
        Ok(f) => f,
        Err(e) => return one_line(&e.to_string()),
    };
    let model = match feeder::build_model(&f, &opts) {
        Ok(m) => m,
        Err(e) => return one_line(&e.to_string()),
    };
    let toml = match feeder::scenario_toml(&f, &model, &opts) {
        Ok(t) => t,
        Err(e) => return one_line(&e.to_string()),
    };
    let s = Scenario::parse("feeder.toml", &toml)
        .unwrap_or_else(|e| panic!("the feeder wrote a scenario gridpoll refuses: {e}"));
    assert_eq!(s.model.n(), f.n_buses() - 1, "one state per non-slack bus");
    assert_eq!(s.model.m(), opts.der_buses.len(), "one input per DER");
    assert_eq!(
        s.model.n_sensors(),
        opts.sensors.len(),
        "one sensor per meter"
    );
    assert_eq!(s.model.horizon, opts.horizon);
    assert_eq!((s.runs, s.seed), (opts.runs, opts.seed));
});
