//! Expanding one level of a pass: the children of its parents, in
//! parallel over fixed chunks, each bounded by the cheap rules (prefix,
//! depth table, envelopes, the linear bound of its solved ancestor, the cuts
//! of its depth) and cut at the pass's threshold.

use super::super::bounds::{self, EnvelopeScratch};
use super::super::level::{Level, NO_MODEL};
use super::{Search, Stats, CHUNK};
use crate::model::kalman::CovWorkspace;
use crate::relax::tail::TailRelaxation;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// What the expansion of part of a level gives.
pub(super) struct Expanded {
    pub(super) level: Level,
    pub(super) stats: Stats,
    /// Smallest bound of a parent that was not expanded (limits).
    pub(super) open_min: f64,
    pub(super) halted: bool,
    /// Bounds of the nodes cut by the pass's threshold alone.
    pub(super) over: Vec<f64>,
}

/// The bounds of nodes a pass cut only because of its threshold (below the
/// incumbent): the next pass's threshold is chosen among them.
struct Exceeded {
    cap: f64,
    lbs: Vec<f64>,
}

impl Exceeded {
    fn new(cap: f64) -> Exceeded {
        Exceeded {
            cap,
            lbs: Vec::new(),
        }
    }

    fn note(&mut self, lb: f64) {
        if lb <= self.cap {
            self.lbs.push(lb);
        }
    }
}

impl<'a> Search<'a> {
    /// Children of the first `limit` parents of `level` (slot `t`), bounded
    /// and cut at `thr`, in order.
    pub(super) fn expand(
        &self,
        level: &Level,
        t: usize,
        thr: f64,
        limit: usize,
        tail: Option<&TailRelaxation>,
    ) -> Expanded {
        let count = limit.min(level.len());
        let chunks: Vec<(usize, usize)> = (0..count)
            .step_by(CHUNK)
            .map(|lo| (lo, (lo + CHUNK).min(count)))
            .collect();
        let halt = AtomicBool::new(false);
        let parts: Vec<Expanded> = chunks
            .par_iter()
            .map(|&(lo, hi)| {
                if halt.load(Ordering::Relaxed) || self.past_time() || self.interrupted() {
                    halt.store(true, Ordering::Relaxed);
                    let open_min = level.lb[lo..hi]
                        .iter()
                        .fold(f64::INFINITY, |m, &v| m.min(v));
                    return Expanded {
                        level: Level::new(level.stride, level.info_len),
                        stats: Stats::default(),
                        open_min,
                        halted: true,
                        over: Vec::new(),
                    };
                }
                self.expand_range(level, t, thr, lo, hi, tail)
            })
            .collect();
        let mut out = Expanded {
            level: Level::new(level.stride, level.info_len),
            stats: Stats::default(),
            open_min: level.lb[count..]
                .iter()
                .fold(f64::INFINITY, |m, &v| m.min(v)),
            halted: false,
            over: Vec::new(),
        };
        for mut part in parts {
            out.stats.add(&part.stats);
            out.open_min = out.open_min.min(part.open_min);
            out.halted |= part.halted;
            out.level.append(part.level);
            out.over.append(&mut part.over);
        }
        out
    }

    fn expand_range(
        &self,
        level: &Level,
        t: usize,
        thr: f64,
        lo: usize,
        hi: usize,
        tail: Option<&TailRelaxation>,
    ) -> Expanded {
        let p = self.p;
        let r = &self.rules;
        let d = t + 1;
        let horizon = p.horizon();
        let sl = self.sl;
        let mut ws = CovWorkspace::new(self.n);
        let mut env_scratch = EnvelopeScratch::new(self.n);
        let mut child = vec![0.0; sl];
        let mut prior = vec![0.0; sl];
        let mut info = vec![0.0; self.n * self.n];
        let mut out = Level::new(level.stride, level.info_len);
        let mut st = Stats::default();
        let mut over = Exceeded::new(self.inc.cost + self.tau);
        let choices = p.choices(t);
        let cuts = &self.cuts[d.min(horizon)];
        for x in lo..hi {
            if level.lb[x] > thr {
                st.pruned_stale += 1;
                over.note(level.lb[x]);
                continue;
            }
            st.expanded += 1;
            // One prediction for all the children (the same bits as a step each).
            p.predict_state(&mut ws, t, level.state(x), &mut prior);
            for (c, sel) in choices.iter().enumerate() {
                st.generated += 1;
                let cost = level.cost[x] + p.update_state(&mut ws, t, &prior, sel, &mut child);
                let mut lb = level.lb[x];
                if r.prefix {
                    lb = lb.max(cost);
                    if lb > thr {
                        st.pruned_prefix += 1;
                        over.note(lb);
                        continue;
                    }
                }
                if let Some(g) = &self.table {
                    lb = lb.max(cost + g[d]);
                    if lb > thr {
                        st.pruned_table += 1;
                        over.note(lb);
                        continue;
                    }
                }
                if (r.all_sensors || r.per_slot) && d < horizon {
                    let e = bounds::envelope_bounds(
                        &self.b,
                        &mut ws,
                        &mut env_scratch,
                        &self.all,
                        self.table.as_deref(),
                        d,
                        p.bounding_state(&child),
                        r.per_slot,
                        thr - cost,
                    );
                    if r.all_sensors {
                        lb = lb.max(cost + e.all_sensors);
                        if lb > thr {
                            st.pruned_all_sensors += 1;
                            over.note(lb);
                            continue;
                        }
                    }
                    if r.per_slot {
                        lb = lb.max(cost + e.per_slot);
                        if lb > thr {
                            st.pruned_per_slot += 1;
                            over.note(lb);
                            continue;
                        }
                    }
                }
                let mut lin = f64::NEG_INFINITY;
                let mi = level.model[x];
                if r.linear && d < horizon && mi != NO_MODEL {
                    let (md, m) = &self.models[mi as usize];
                    lin = level.lin[x] + m.reduced.get(t - md).map_or(0.0, |row| row[c]);
                    lb = lb.max(lin);
                    if lb > thr {
                        st.pruned_linear += 1;
                        over.note(lb);
                        continue;
                    }
                }
                let mut have_info = false;
                if let Some(tail) = tail {
                    if tail.information_into(&mut ws, p.bounding_state(&child), &mut info) {
                        have_info = true;
                        for cut in cuts {
                            lb = lb.max(cost + cut.at_slice(&info));
                        }
                    }
                    if lb > thr {
                        st.pruned_cut += 1;
                        over.note(lb);
                        continue;
                    }
                }
                out.states.extend_from_slice(&child);
                out.cost.push(cost);
                out.lb.push(lb);
                out.parent.push(x as u32);
                out.choice.push(c as u32);
                out.model.push(if lin.is_finite() { mi } else { NO_MODEL });
                out.lin.push(lin);
                out.solved.push(false);
                if out.info_len > 0 {
                    if have_info {
                        out.info.extend_from_slice(&info);
                    } else {
                        // NaN: no cut is ever evaluated at this node.
                        out.info.extend(std::iter::repeat_n(f64::NAN, out.info_len));
                    }
                }
            }
        }
        Expanded {
            level: out,
            stats: st,
            open_min: f64::INFINITY,
            halted: false,
            over: over.lbs,
        }
    }
}
