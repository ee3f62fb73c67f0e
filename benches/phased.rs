//! The three-phase power flow on the IEEE 123-node feeder: one solve from
//! the no-load start, one warm-started solve after a 2 % load step (what a
//! closed loop does every slot), and reading, importing and factoring the
//! feeder.
//!
//! `cargo bench --bench phased` (criterion medians in
//! `target/criterion/phased*/*/new/estimates.json`).

use criterion::{criterion_group, criterion_main, Criterion};
use gridpoll::feeder::opendss::{network, read_script};
use gridpoll::feeder::phased::{Operating, PfSettings};
use std::path::PathBuf;

fn ieee123() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios/data/opendss/IEEETestCases/123Bus/Run_IEEE123Bus.DSS")
}

fn power_flow(c: &mut Criterion) {
    let circuit = read_script(&ieee123()).expect("shipped script");
    let net = network(&circuit).expect("imports").network;
    let settings = PfSettings::default();
    let nominal = Operating::default();
    let stepped = Operating {
        load_scale: vec![1.02; net.loads.len()],
        ..Operating::default()
    };
    let mut g = c.benchmark_group("phased ieee123");
    g.bench_function("power flow from the no-load start", |b| {
        b.iter(|| {
            let mut v = Vec::new();
            let out = net.solve(&nominal, &mut v, &settings).expect("solves");
            assert!(out.converged);
            v
        })
    });
    let mut v = Vec::new();
    net.solve(&nominal, &mut v, &settings).expect("solves");
    let mut up = false;
    g.bench_function("power flow warm-started after a 2 % load step", |b| {
        b.iter(|| {
            up = !up;
            let op = if up { &stepped } else { &nominal };
            let out = net.solve(op, &mut v, &settings).expect("solves");
            assert!(out.converged);
        })
    });
    g.sample_size(20);
    g.bench_function("read, import and factor", |b| {
        b.iter(|| network(&read_script(&ieee123()).expect("reads")).expect("imports"))
    });
    g.finish();
}

criterion_group!(benches, power_flow);
criterion_main!(benches);
