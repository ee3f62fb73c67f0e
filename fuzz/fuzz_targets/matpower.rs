//! Fuzz target `matpower`: the path from a MATPOWER case file to a gridpoll
//! model — `parse_case` (lexer, expression interpreter, tables),
//! `import_case` (the radial tree, DER and meter rules, the load-walk model)
//! and the AC power flow at the case's loads.
//!
//! Input: the bytes of a case file (UTF-8; anything else is skipped, as the
//! reader takes `&str`).
//!
//! What it checks:
//! - nothing panics or runs away;
//! - every error is one line; a reader error starts with the file name and a
//!   line number (`fuzz.m:LINE: …`), which is how a user finds it;
//! - an imported case gives a model of the right shape: one state per
//!   non-slack bus (square `A`, `Q`, `P0`), one `B` column per DER, one
//!   sensor per meter, every matrix finite, meters and DERs on real buses;
//! - the AC power flow at the published loads converges or says why in one
//!   line (a `FeederError`), never a NaN voltage reported as a solution.
//!
//! Cases are capped at 60 buses and 120 branches (dense sensitivities and
//! eigen-decompositions of that size).

#![no_main]

use gridpoll::feeder::{import_case, parse_case, FeederOptions};
use libfuzzer_sys::fuzz_target;

const MAX_BUSES: usize = 60;
const MAX_BRANCHES: usize = 120;

fn one_line(msg: &str) {
    assert!(
        !msg.contains(['\n', '\r', '\u{2028}', '\u{2029}', '\u{85}']),
        "message must be one line: {msg:?}"
    );
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let case = match parse_case(text, "fuzz.m") {
        Ok(c) => c,
        Err(e) => {
            let msg = e.to_string();
            one_line(&msg);
            let rest = msg.strip_prefix("fuzz.m:").expect("names the file");
            let line: String = rest.chars().take_while(char::is_ascii_digit).collect();
            assert!(!line.is_empty(), "names a line: {msg}");
            return;
        }
    };
    if case.buses.len() > MAX_BUSES || case.branches.len() > MAX_BRANCHES {
        return;
    }
    let n_buses_in_service = case.buses.len();
    let imp = match import_case(case, &FeederOptions::imported()) {
        Ok(i) => i,
        Err(e) => {
            one_line(&e.to_string());
            return;
        }
    };
    let m = &imp.model;
    let n = imp.feeder.n_buses() - 1;
    assert!(imp.feeder.n_buses() <= n_buses_in_service);
    assert_eq!(m.state_buses.len(), n);
    for mat in [&m.a, &m.q, &m.p0] {
        assert_eq!((mat.nrows(), mat.ncols()), (n, n));
        assert!(mat.iter().all(|v| v.is_finite()), "finite model");
    }
    assert_eq!(m.b.nrows(), n);
    assert_eq!(m.b.ncols(), m.der_buses.len());
    assert!(m.b.iter().all(|v| v.is_finite()));
    assert_eq!(m.sensors.len(), imp.spec.sensors.len());
    for bus in imp.meter_buses().iter().chain(&m.der_buses) {
        assert!(imp.feeder.bus_ids.contains(bus), "bus {bus} is in the feeder");
    }
    match imp.feeder.ac_profile(1.0) {
        Ok(v) => assert!(v.iter().all(|x| x.is_finite()), "a solution is finite"),
        Err(e) => one_line(&e.to_string()),
    }
});
