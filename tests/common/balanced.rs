//! A balanced three-phase copy of a single-phase radial feeder: every
//! branch `z·I₃` (phases uncoupled, no charging), every bus load a third
//! per phase at constant power, a near-ideal source at the slack voltage.
//! A balanced feeder with uncoupled phases is three copies of its
//! positive-sequence network, so this is the oracle the three-phase code is
//! checked against with the single-phase code's own answers.

use gridpoll::feeder::phased::{
    line_yprim, source_thevenin, BranchKind, Builder, Conductor, LoadModel, PhasedNetwork, C,
};
use gridpoll::feeder::Feeder;

/// The copy of `feeder`; bus names are the single-phase bus numbers.
pub fn balanced_copy(feeder: &Feeder) -> PhasedNetwork {
    let (kv, mva) = (feeder.base_kv, feeder.base_mva);
    let zb = kv * kv / mva;
    let v0 = kv * 1000.0 / 3f64.sqrt();
    let mut b = Builder::new("balanced copy");
    let ids: Vec<usize> = feeder
        .bus_ids
        .iter()
        .map(|id| b.bus(&id.to_string()))
        .collect();
    let three = |bus: usize| {
        (1..=3)
            .map(|p| Conductor { bus, node: p })
            .collect::<Vec<_>>()
    };
    for k in 0..feeder.n_buses() {
        if let Some(p) = feeder.parent[k] {
            let (r, x) = (feeder.r_pu[k] * zb, feeder.x_pu[k] * zb);
            let diag = |s: f64| {
                (0..9)
                    .map(|i| if i % 4 == 0 { s } else { 0.0 })
                    .collect::<Vec<_>>()
            };
            let y = line_yprim(&diag(r), &diag(x), &[0.0; 9], 3, 0.0).unwrap();
            let mut cs = three(ids[p]);
            cs.extend(three(ids[k]));
            b.branch(&format!("Line.{k}"), BranchKind::Line, cs, y);
        }
        let s = C::new(feeder.p_load_pu[k], feeder.q_load_pu[k]) * (mva * 1e6 / 3.0);
        if s.norm() > 0.0 {
            let model = LoadModel::opendss(1, (1.0, 2.0), 0.0, 100.0, 0.0);
            let els = (1..=3)
                .map(|p| {
                    (
                        Conductor {
                            bus: ids[k],
                            node: p,
                        },
                        Conductor {
                            bus: ids[k],
                            node: 0,
                        },
                        s,
                        v0,
                    )
                })
                .collect();
            b.load(&format!("Load.{k}"), ids[k], false, model, els);
        }
    }
    let z = C::new(1e-9, 0.0);
    let (y, e) = source_thevenin(z, z, kv, feeder.slack_voltage, 0.0).unwrap();
    b.source(ids[0], [1, 2, 3], y, e);
    b.finish(&[kv]).unwrap()
}
