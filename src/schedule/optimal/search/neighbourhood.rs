//! Large-neighbourhood search around the incumbent: windows of consecutive
//! slots re-optimised exactly with the rest of the schedule fixed, each by a
//! nested branch and bound on the problem whose other slots admit only the
//! incumbent's selection ([`Problem::with_fixed_slots`]).
//!
//! The seeds and their polish change one slot (or swap two) at a time; a
//! schedule they leave can still be improved by changing several
//! consecutive slots together, and the main search, which proves bounds
//! from the root, reaches such a schedule only at the end of its deepest
//! pass. A window's search starts from the incumbent, so it never returns
//! anything worse; a node budget, not the clock, bounds it, so what it finds
//! is the same on every machine and thread count (only a time limit or
//! Ctrl-C, which stop the whole search, make it depend on the clock).

use super::super::incumbent;
use super::super::{Optimal, Rules};
use super::{run_nested, Search};
use crate::model::problem::{Problem, Selection};

/// Leaves a window's tree may have (`C^w ≤ 2^30`: 10 slots of 8 choices).
const WINDOW_LEAVES: f64 = (1u64 << 30) as f64;

/// Expansions one window's nested search may take: as many as the main
/// search has expanded, within these bounds (so the first windows, tried
/// while the main search's passes are short, are short too).
const WINDOW_NODES: (u64, u64) = (2_000, 20_000);

/// Slots of a window: the most whose tree has at most [`WINDOW_LEAVES`]
/// leaves, at least 2; `0` when a window would be the whole horizon (the
/// main search is that window).
fn window_len(problem: &Problem) -> usize {
    let horizon = problem.horizon();
    let c = (0..horizon)
        .map(|k| problem.choices(k).len())
        .max()
        .unwrap_or(1);
    if c < 2 {
        return 0;
    }
    let w = (WINDOW_LEAVES.ln() / (c as f64).ln()).floor().max(2.0) as usize;
    if w >= horizon {
        0
    } else {
        w
    }
}

/// The windows `[a, b)` of `w` slots, one every `w / 2` slots, the last one
/// ending at the horizon.
fn windows(horizon: usize, w: usize) -> Vec<(usize, usize)> {
    let stride = (w / 2).max(1);
    let mut out = Vec::new();
    let mut a = 0;
    loop {
        let b = (a + w).min(horizon);
        out.push((b.saturating_sub(w), b));
        if b == horizon {
            break;
        }
        a += stride;
    }
    out
}

/// The best schedule that differs from `(path, cost)` only in slots
/// `a..b`, found by a nested search of at most `limits.0` expansions stopped
/// at `limits.1` seconds: `Some` when it is cheaper than `cost`,
/// with its cost summed on `problem` as the tree sums it. The nested
/// search's expansions are added to `nodes`.
fn reoptimise(
    opt: &Optimal,
    problem: &Problem,
    rules: &Rules,
    (path, cost): (&[usize], f64),
    (a, b): (usize, usize),
    limits: (u64, Option<f64>),
    nodes: &mut u64,
) -> Option<(Vec<usize>, f64)> {
    let fixed: Vec<Option<Selection>> = (0..problem.horizon())
        .map(|k| (k < a || k >= b).then(|| problem.choices(k)[path[k]].clone()))
        .collect();
    let m = problem.with_fixed_slots(&fixed);
    // A free slot keeps its availability, so its choices (and their order)
    // are the same as in `problem`; a fixed slot has one choice.
    let start: Vec<usize> = (0..problem.horizon())
        .map(|k| if fixed[k].is_some() { 0 } else { path[k] })
        .collect();
    let start_cost = incumbent::path_cost(&m, &start);
    let nested_rules = Rules {
        seed_incumbent: false,
        seed_relaxed: false,
        neighbourhood: false,
        ..rules.clone()
    };
    let mut nested = Optimal::new(limits.0, limits.1).with_rules(nested_rules.clone());
    nested.interruptible = opt.interruptible;
    let out = run_nested(&nested, &m, nested_rules, (&start, start_cost));
    *nodes += out.stats.expanded;
    if out.inc.cost >= start_cost {
        return None;
    }
    let found: Vec<usize> = (0..problem.horizon())
        .map(|k| {
            if fixed[k].is_some() {
                path[k]
            } else {
                out.inc.path[k]
            }
        })
        .collect();
    let c = incumbent::path_cost(problem, &found);
    (c < cost).then_some((found, c))
}

impl<'a> Search<'a> {
    /// The large-neighbourhood search between passes: the next windows of
    /// the incumbent, in turn, while the nested searches
    /// have expanded fewer than a quarter of the main one's nodes, so they
    /// take about a fifth of the work at most (the first window runs at
    /// once); it ends once a whole round of windows has improved nothing.
    pub(super) fn neighbourhood(&mut self) {
        let horizon = self.p.horizon();
        let w = window_len(self.p);
        if !self.rules.neighbourhood || w == 0 || self.inc.path.len() != horizon {
            return;
        }
        let wins = windows(horizon, w);
        let (lo, hi) = WINDOW_NODES;
        while self.lns_idle < wins.len()
            && (self.stats.neighbourhood_windows == 0
                || 4 * self.stats.neighbourhood_nodes < self.stats.expanded)
        {
            if self.past_time() || self.interrupted() {
                return;
            }
            let win = wins[self.lns_next % wins.len()];
            self.lns_next += 1;
            self.stats.neighbourhood_windows += 1;
            let (path, cost) = (self.inc.path.clone(), self.inc.cost);
            let found = reoptimise(
                self.opt,
                self.p,
                &self.rules,
                (&path, cost),
                win,
                (self.stats.expanded.clamp(lo, hi), self.remaining()),
                &mut self.stats.neighbourhood_nodes,
            );
            match found {
                Some((path, cost)) => {
                    self.stats.neighbourhood_improvements += 1;
                    self.offer(&path, cost, "neighbourhood");
                    self.record(0);
                    self.lns_idle = 0;
                }
                None => self.lns_idle += 1,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(k: usize) -> Problem {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper.toml");
        let mut sc = crate::scenario::Scenario::load(&path).expect("the paper scenario loads");
        sc.model.horizon = k;
        sc.problem().expect("the paper problem")
    }

    /// The cheapest filling of slots `a..b` of `path`, by enumeration.
    fn enumerated(p: &Problem, path: &[usize], (a, b): (usize, usize)) -> (Vec<usize>, f64) {
        let mut best = (path.to_vec(), incumbent::path_cost(p, path));
        let mut cur = path.to_vec();
        let total: usize = (a..b).map(|k| p.choices(k).len()).product();
        for mut code in 0..total {
            for (k, slot) in cur.iter_mut().enumerate().take(b).skip(a) {
                let c = p.choices(k).len();
                *slot = code % c;
                code /= c;
            }
            let c = incumbent::path_cost(p, &cur);
            if c < best.1 || (c == best.1 && cur < best.0) {
                best = (cur.clone(), c);
            }
        }
        best
    }

    #[test]
    fn a_window_is_reoptimised_to_its_enumerated_optimum() {
        let p = paper(10);
        let opt = Optimal::new(u64::MAX, None);
        for start in [vec![0usize; 10], (0..10).map(|k| k % 3).collect::<Vec<_>>()] {
            let cost = incumbent::path_cost(&p, &start);
            for win in windows(10, 4) {
                let (best, best_cost) = enumerated(&p, &start, win);
                let mut nodes = 0;
                let got = reoptimise(
                    &opt,
                    &p,
                    &Rules::default(),
                    (&start, cost),
                    win,
                    (u64::MAX, None),
                    &mut nodes,
                );
                match got {
                    Some((path, c)) => {
                        assert_eq!(c.to_bits(), best_cost.to_bits(), "window {win:?}");
                        assert_eq!(path, best, "window {win:?}: the first optimum");
                        assert!(nodes > 0);
                    }
                    None => assert!(best_cost >= cost, "window {win:?}: {best_cost} < {cost}"),
                }
            }
        }
    }

    /// Oracle: the closed form, the largest `w` with `c^w ≤ 2^30`: 18 for the
    /// paper's three sensors (3^18 = 387 420 489 ≤ 2^30 = 1 073 741 824 <
    /// 3^19), 30 for two of them; `0` once a window would be the whole
    /// horizon.
    #[test]
    fn a_window_is_as_long_as_its_tree_allows() {
        assert_eq!(window_len(&paper(40)), 18);
        assert_eq!(window_len(&paper(19)), 18);
        assert_eq!(window_len(&paper(18)), 0);
        // Two sensors: 2^30 leaves are exactly 30 slots.
        let two = |k: usize| {
            let path =
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper.toml");
            let mut sc = crate::scenario::Scenario::load(&path).expect("loads");
            sc.model.horizon = k;
            sc.model.sensors.truncate(2);
            sc.problem().expect("two sensors")
        };
        assert_eq!(window_len(&two(40)), 30);
        assert_eq!(window_len(&two(30)), 0);
    }

    #[test]
    fn the_windows_cover_the_horizon_with_half_overlaps() {
        assert_eq!(windows(40, 10).first(), Some(&(0, 10)));
        assert_eq!(windows(40, 10).last(), Some(&(30, 40)));
        assert_eq!(windows(40, 10).len(), 7);
        assert_eq!(windows(12, 10), vec![(0, 10), (2, 12)]);
        assert_eq!(windows(7, 3), vec![(0, 3), (1, 4), (2, 5), (3, 6), (4, 7)]);
    }
}
