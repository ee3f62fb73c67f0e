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

use gridpoll::feeder::{
    self, Dynamics, Feeder, FeederOptions, MeterClass, MeterSet, ScenarioCounts,
};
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

/// The fuzzed options: the model's, the counts, and the data's bases.
struct Fuzzed {
    opts: FeederOptions,
    counts: ScenarioCounts,
    base_kv: f64,
    base_mva: f64,
}

fn options(text: &str) -> Fuzzed {
    let mut o = FeederOptions::ieee33();
    let mut counts = ScenarioCounts::ieee33();
    let (mut base_kv, mut base_mva) = (feeder::csv::IEEE33_BASE_KV, feeder::csv::IEEE33_BASE_MVA);
    let (mut a_self, mut a_coupling, mut load_fluctuation) = (
        feeder::DEFAULT_A_SELF,
        feeder::DEFAULT_A_COUPLING,
        feeder::DEFAULT_LOAD_FLUCTUATION,
    );
    for line in text.lines() {
        let Some((k, v)) = line.split_once('=') else {
            continue;
        };
        let v = v.trim();
        macro_rules! set {
            ($($target:expr => $f:ident),*) => {
                match k.trim() {
                    $(stringify!($f) => {
                        if let Ok(x) = v.parse() {
                            $target = x;
                        }
                    })*
                    "der_buses" => {
                        if let Ok(b) = v.split(',').map(|b| b.trim().parse()).collect() {
                            o.der_buses = Some(b);
                        }
                    }
                    "sensors" => {
                        let parsed: Option<Vec<MeterClass>> = v
                            .split(',')
                            .map(|s| {
                                let (b, n) = s.split_once(':')?;
                                Some(MeterClass {
                                    name: b.trim().to_string(),
                                    std_pu: n.trim().parse().ok()?,
                                    buses: MeterSet::Buses(vec![b.trim().parse().ok()?]),
                                })
                            })
                            .collect();
                        if let Some(s) = parsed {
                            o.meters = s;
                        }
                    }
                    _ => {}
                }
            };
        }
        set!(
            base_kv => base_kv,
            base_mva => base_mva,
            o.der_step_mvar => der_step_mvar,
            o.voltage_unit_pu => voltage_unit_pu,
            a_self => a_self,
            a_coupling => a_coupling,
            load_fluctuation => load_fluctuation,
            o.noise_floor_std_pu => noise_floor_std_pu,
            o.load_step => load_step,
            o.deviation_weight => deviation_weight,
            o.der_cost => der_cost,
            counts.horizon => horizon,
            counts.window => window,
            counts.slots_per_step => slots_per_step,
            counts.runs => runs,
            counts.seed => seed
        );
    }
    o.dynamics = Dynamics::Stylised {
        a_self,
        a_coupling,
        load_fluctuation,
    };
    Fuzzed {
        opts: o,
        counts,
        base_kv,
        base_mva,
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut parts = text.splitn(3, "\n%%\n");
    let (bus_text, line_text) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let Fuzzed {
        opts,
        counts,
        base_kv,
        base_mva,
    } = options(parts.next().unwrap_or(""));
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
        base_kv,
        base_mva,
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
    if let Err((field, message)) =
        gridpoll::scenario::check_counts(&(&counts).into(), model.sensors.len())
    {
        return one_line(&format!("{field}: {message}"));
    }
    let toml = match feeder::scenario_toml(&f, &model, &opts, &counts) {
        Ok(t) => t,
        Err(e) => return one_line(&e.to_string()),
    };
    let s = Scenario::parse("feeder.toml", &toml)
        .unwrap_or_else(|e| panic!("the feeder wrote a scenario gridpoll refuses: {e}"));
    assert_eq!(s.model.n(), f.n_buses() - 1, "one state per non-slack bus");
    assert_eq!(s.model.m(), model.der_buses.len(), "one input per DER");
    assert_eq!(
        s.model.n_sensors(),
        model.sensors.len(),
        "one sensor per meter"
    );
    assert_eq!(s.model.horizon, counts.horizon);
    assert_eq!((s.runs, s.seed), (counts.runs, counts.seed));
});
