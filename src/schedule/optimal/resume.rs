//! Searches that resume: the state of a running branch and bound saved
//! compactly ([`SavedSearch`]), and a search continued from it.
//!
//! **What is saved.** The pass in progress (its number, threshold, whether
//! it is the budgeted exact one), the proven bound, the incumbent's path,
//! the counters, and the open level: the nodes of one depth that every
//! schedule not yet excluded goes through, each with its proven bound. The
//! nodes are kept as the tree of their live ancestors — per depth, a parent
//! index and a choice for every node with an open descendant — so a node of
//! depth `d` costs eight bytes per depth it shares with no other open node,
//! and its covariance is recomputed on resume by the same [`Problem::step`]
//! calls in the same order, so its state and cost are the same bits as in
//! the search that saved it. A pass boundary is saved as depth 0 (the next
//! pass starts at the root).
//!
//! **What is not.** Caches: solved relaxations, their linear models and the
//! cuts of each depth. A resumed search re-derives the depth table and the
//! root relaxation (deterministic) and bounds the open nodes' children
//! without their ancestors' linear models, so its node counts differ from an
//! uninterrupted search's, never its answer: a node is pruned only by a
//! valid bound exceeding the incumbent by the tie margin, so the
//! lexicographically first optimum is reached either way, and a proven
//! search ends with the bound equal to it.
//!
//! **Why it is valid.** The saved bound was proven; every schedule either
//! goes through an open node, or was excluded by a bound at least the saved
//! one (the argument of the anytime bound, module `search`). A time limit
//! applies to the resumed run alone; the node counters (and so
//! `max_nodes`) continue from the saved ones.
//!
//! **The file.** Little-endian binary: a magic string and version, the
//! problem's fingerprint ([`fingerprint`]), the fields, and an FNV-1a
//! checksum of everything before it, so a truncated or foreign file is
//! refused with a reason rather than resumed.

use crate::model::kalman::CovWorkspace;
use crate::model::problem::Problem;
use std::sync::{Arc, Mutex};

const MAGIC: &[u8; 12] = b"gridpoll-bnb";
const VERSION: u32 = 1;

/// A search saved at a level (or pass) boundary.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedSearch {
    pub(super) fingerprint: u64,
    /// The search proved its incumbent optimal.
    pub(super) finished: bool,
    /// Number of the pass in progress (1 = the first).
    pub(super) pass: u32,
    /// Threshold of that pass (`∞` for the exact one).
    pub(super) t_pass: f64,
    /// The pass is the exact one under the node budget.
    pub(super) direct: bool,
    /// The proven bound.
    pub(super) lb: f64,
    pub(super) inc_path: Vec<u32>,
    pub(super) inc_cost: f64,
    pub(super) inc_source: String,
    /// Thresholds of the earlier passes and whether each completed.
    pub(super) passes: Vec<(f64, bool)>,
    /// Bounds of the nodes the pass cut by its threshold so far.
    pub(super) exceeded: Vec<f64>,
    /// The search's counters ([`super::search`]'s `Stats`, in its order).
    pub(super) counters: Vec<u64>,
    /// Nodes expanded and generated in the pass so far.
    pub(super) expanded_in_pass: u64,
    pub(super) generated_in_pass: u64,
    /// The work estimates of the solve budget.
    pub(super) step_work: f64,
    pub(super) solve_work: f64,
    /// Nodes kept at each depth of the pass so far.
    pub(super) level_sizes: Vec<u64>,
    /// The open nodes' live ancestors: per depth `1..=d`, parent index in
    /// the depth above and choice index, in lexicographic order.
    pub(super) tree: Vec<(Vec<u32>, Vec<u32>)>,
    /// Proven bound of each open node (the deepest level of `tree`).
    pub(super) open_lb: Vec<f64>,
    /// Seconds the saving search had run.
    pub(super) seconds: f64,
}

impl SavedSearch {
    /// The proven lower bound on the optimum.
    pub fn lower_bound(&self) -> f64 {
        self.lb
    }

    /// The incumbent's objective.
    pub fn incumbent_cost(&self) -> f64 {
        self.inc_cost
    }

    /// Whether the saved search had proven its incumbent optimal.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// The open nodes' depth (0: a pass about to start at the root).
    pub fn depth(&self) -> usize {
        self.tree.len()
    }

    /// Number of open nodes (1 at depth 0: the root).
    pub fn open_nodes(&self) -> usize {
        if self.tree.is_empty() {
            1
        } else {
            self.open_lb.len()
        }
    }

    /// The pass in progress.
    pub fn pass(&self) -> u32 {
        self.pass
    }

    /// Nodes expanded by the saving search.
    pub fn nodes_expanded(&self) -> u64 {
        self.counters.first().copied().unwrap_or(0)
    }

    /// Whether this search was saved for `problem`.
    pub fn matches(&self, problem: &Problem) -> bool {
        self.fingerprint == fingerprint(problem)
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer(Vec::new());
        w.0.extend_from_slice(MAGIC);
        w.u32(VERSION);
        w.u64(self.fingerprint);
        w.u32(self.finished as u32);
        w.u32(self.pass);
        w.f64(self.t_pass);
        w.u32(self.direct as u32);
        w.f64(self.lb);
        w.u32s(&self.inc_path);
        w.f64(self.inc_cost);
        w.u64(self.inc_source.len() as u64);
        w.0.extend_from_slice(self.inc_source.as_bytes());
        w.u64(self.passes.len() as u64);
        for &(t, done) in &self.passes {
            w.f64(t);
            w.u32(done as u32);
        }
        w.f64s(&self.exceeded);
        w.u64s(&self.counters);
        w.u64(self.expanded_in_pass);
        w.u64(self.generated_in_pass);
        w.f64(self.step_work);
        w.f64(self.solve_work);
        w.u64s(&self.level_sizes);
        w.u64(self.tree.len() as u64);
        for (parent, choice) in &self.tree {
            w.u32s(parent);
            w.u32s(choice);
        }
        w.f64s(&self.open_lb);
        w.f64(self.seconds);
        let sum = fnv(FNV_START, &w.0);
        w.u64(sum);
        w.0
    }

    /// Reads a file written by [`SavedSearch::to_bytes`]; the error says
    /// what is wrong with it.
    pub fn from_bytes(bytes: &[u8]) -> Result<SavedSearch, String> {
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err("not a saved search (no gridpoll-bnb header)".into());
        }
        if bytes.len() < MAGIC.len() + 12 {
            return Err("truncated saved search".into());
        }
        let (body, sum) = bytes.split_at(bytes.len() - 8);
        let sum = u64::from_le_bytes(sum.try_into().expect("eight bytes"));
        if fnv(FNV_START, body) != sum {
            return Err("saved search is damaged (checksum mismatch)".into());
        }
        let mut r = Reader {
            b: body,
            at: MAGIC.len(),
        };
        let version = r.u32()?;
        if version != VERSION {
            return Err(format!(
                "saved search has format version {version}, this gridpoll reads {VERSION}"
            ));
        }
        let fingerprint = r.u64()?;
        let finished = r.u32()? != 0;
        let pass = r.u32()?;
        let t_pass = r.f64()?;
        let direct = r.u32()? != 0;
        let lb = r.f64()?;
        let inc_path = r.u32s()?;
        let inc_cost = r.f64()?;
        let len = r.len(1)?;
        let inc_source = String::from_utf8(r.take(len)?.to_vec())
            .map_err(|_| "saved search: incumbent source is not UTF-8".to_string())?;
        let np = r.len(12)?;
        let mut passes = Vec::with_capacity(np);
        for _ in 0..np {
            let t = r.f64()?;
            passes.push((t, r.u32()? != 0));
        }
        let exceeded = r.f64s()?;
        let counters = r.u64s()?;
        let expanded_in_pass = r.u64()?;
        let generated_in_pass = r.u64()?;
        let step_work = r.f64()?;
        let solve_work = r.f64()?;
        let level_sizes = r.u64s()?;
        let depth = r.len(16)?;
        let mut tree = Vec::with_capacity(depth);
        for _ in 0..depth {
            let parent = r.u32s()?;
            let choice = r.u32s()?;
            if parent.len() != choice.len() {
                return Err("saved search: a depth has unequal parent and choice lists".into());
            }
            tree.push((parent, choice));
        }
        let open_lb = r.f64s()?;
        let seconds = r.f64()?;
        if r.at != r.b.len() {
            return Err("saved search: trailing bytes".into());
        }
        let s = SavedSearch {
            fingerprint,
            finished,
            pass,
            t_pass,
            direct,
            lb,
            inc_path,
            inc_cost,
            inc_source,
            passes,
            exceeded,
            counters,
            expanded_in_pass,
            generated_in_pass,
            step_work,
            solve_work,
            level_sizes,
            tree,
            open_lb,
            seconds,
        };
        s.check_tree()?;
        Ok(s)
    }

    /// The tree's indices are in range and in order, and every open node
    /// has a bound.
    fn check_tree(&self) -> Result<(), String> {
        let mut above = 1usize;
        for (j, (parent, _)) in self.tree.iter().enumerate() {
            if parent.windows(2).any(|w| w[0] > w[1]) || parent.iter().any(|&p| p as usize >= above)
            {
                return Err(format!(
                    "saved search: depth {} has parent indices out of order or range",
                    j + 1
                ));
            }
            above = parent.len();
        }
        if !self.tree.is_empty() && self.open_lb.len() != above {
            return Err("saved search: open nodes and bounds differ in number".into());
        }
        Ok(())
    }

    /// Checks the saved paths against `problem`'s choices (after
    /// [`SavedSearch::matches`], a damaged file's last line of defence).
    pub(super) fn check_choices(&self, problem: &Problem) -> Result<(), String> {
        let horizon = problem.horizon();
        if self.tree.len() > horizon
            || (!self.inc_path.is_empty() && self.inc_path.len() != horizon)
        {
            return Err("saved search: paths longer than the horizon".into());
        }
        for (k, (_, choice)) in self.tree.iter().enumerate() {
            let c = problem.choices(k).len() as u32;
            if choice.iter().any(|&x| x >= c) {
                return Err(format!(
                    "saved search: slot {} has a choice out of range",
                    k + 1
                ));
            }
        }
        for (k, &x) in self.inc_path.iter().enumerate() {
            if x as usize >= problem.choices(k).len() {
                return Err("saved search: the incumbent has a choice out of range".into());
            }
        }
        Ok(())
    }
}

/// Compacts `history` (per depth, parent and choice of every kept node) to
/// the ancestors of the deepest level's nodes, re-indexed and in order.
pub(super) fn compact_tree(history: &[(Vec<u32>, Vec<u32>)]) -> Vec<(Vec<u32>, Vec<u32>)> {
    let Some(last) = history.last() else {
        return Vec::new();
    };
    let mut keep = vec![true; last.0.len()];
    let mut out: Vec<(Vec<u32>, Vec<u32>)> = vec![(Vec::new(), Vec::new()); history.len()];
    for j in (0..history.len()).rev() {
        let (parent, choice) = &history[j];
        let above_len = if j == 0 { 1 } else { history[j - 1].0.len() };
        let mut keep_above = vec![false; above_len];
        for (y, &k) in keep.iter().enumerate() {
            if k {
                keep_above[parent[y] as usize] = true;
            }
        }
        // New index of each kept node of the depth above.
        let mut index = vec![u32::MAX; above_len];
        let mut next = 0u32;
        for (x, &k) in keep_above.iter().enumerate() {
            if k {
                index[x] = next;
                next += 1;
            }
        }
        let (p, c) = &mut out[j];
        for (y, &k) in keep.iter().enumerate() {
            if k {
                p.push(index[parent[y] as usize]);
                c.push(choice[y]);
            }
        }
        keep = keep_above;
    }
    out
}

/// The planning states and costs of the deepest level of `tree`, replayed
/// from the root by `problem.step` exactly as the search computed them.
pub(super) fn replay(problem: &Problem, tree: &[(Vec<u32>, Vec<u32>)]) -> (Vec<f64>, Vec<f64>) {
    let sl = problem.state_len();
    let mut ws = CovWorkspace::new(problem.n());
    let mut states = problem.initial_state();
    let mut cost = vec![0.0];
    let mut child = vec![0.0; sl];
    for (t, (parent, choice)) in tree.iter().enumerate() {
        let choices = problem.choices(t);
        let mut next_states = Vec::with_capacity(parent.len() * sl);
        let mut next_cost = Vec::with_capacity(parent.len());
        for (&x, &c) in parent.iter().zip(choice) {
            let x = x as usize;
            let step = problem.step(
                &mut ws,
                t,
                &states[x * sl..(x + 1) * sl],
                &choices[c as usize],
                &mut child,
            );
            next_cost.push(cost[x] + step);
            next_states.extend_from_slice(&child);
        }
        states = next_states;
        cost = next_cost;
    }
    (states, cost)
}

/// A number that changes when anything the search depends on changes: the
/// horizon, the choices of every slot, the objective, the initial state,
/// and the bits of the costs of two probe schedules (the first choice in
/// every slot, and the last), which pass through every matrix of the model.
pub fn fingerprint(problem: &Problem) -> u64 {
    let mut h = FNV_START;
    let mut word = |v: u64| h = fnv(h, &v.to_le_bytes());
    word(problem.horizon() as u64);
    word(problem.n() as u64);
    word(problem.state_len() as u64);
    for b in problem.objective.label().bytes() {
        word(b as u64);
    }
    for k in 0..problem.horizon() {
        let cs = problem.choices(k);
        word(cs.len() as u64);
        for c in cs {
            word(c.len() as u64);
            for &i in c {
                word(i as u64);
            }
        }
    }
    for v in problem.initial_state() {
        word(v.to_bits());
    }
    let first: Vec<usize> = vec![0; problem.horizon()];
    let last: Vec<usize> = (0..problem.horizon())
        .map(|k| problem.choices(k).len().saturating_sub(1))
        .collect();
    for path in [first, last] {
        word(super::incumbent::path_cost(problem, &path).to_bits());
    }
    h
}

/// Where a search sends its state (the CLI writes it to a file, atomically).
pub type StateSink = Arc<dyn Fn(&SavedSearch) + Send + Sync>;

/// What a command asks of the searches it starts: save their state, and
/// continue one saved before.
#[derive(Clone, Default)]
pub struct Session {
    /// Receives the state every [`SAVE_INTERVAL`] seconds, when the search
    /// stops and when it ends.
    pub save: Option<StateSink>,
    /// The search to continue.
    pub resume: Option<Arc<SavedSearch>>,
}

/// Seconds between two saves of a running search: the nodes are a large
/// write, and a killed search loses at most this much work.
pub const SAVE_INTERVAL: f64 = 5.0;

static SESSION: Mutex<Option<Session>> = Mutex::new(None);

/// Sets the session of every search started while it is set (the CLI
/// builds its schedulers by name, as with the progress observer); `None`
/// clears it.
pub fn set_global_session(session: Option<Session>) {
    *SESSION.lock().unwrap_or_else(|e| e.into_inner()) = session;
}

pub(super) fn global_session() -> Option<Session> {
    SESSION.lock().unwrap_or_else(|e| e.into_inner()).clone()
}

const FNV_START: u64 = 0xcbf2_9ce4_8422_2325;

fn fnv(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

struct Writer(Vec<u8>);

impl Writer {
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        for &x in v {
            self.u32(x);
        }
    }
    fn u64s(&mut self, v: &[u64]) {
        self.u64(v.len() as u64);
        for &x in v {
            self.u64(x);
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for &x in v {
            self.f64(x);
        }
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.b.len())
            .ok_or_else(|| "truncated saved search".to_string())?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }
    /// A length whose items take at least `item` bytes each (so a damaged
    /// length cannot ask for more memory than the file could hold).
    fn len(&mut self, item: usize) -> Result<usize, String> {
        let n = self.u64()?;
        let left = (self.b.len() - self.at) as u64;
        if n.saturating_mul(item as u64) > left {
            return Err("truncated saved search".into());
        }
        Ok(n as usize)
    }
    fn u32s(&mut self) -> Result<Vec<u32>, String> {
        let n = self.len(4)?;
        (0..n).map(|_| self.u32()).collect()
    }
    fn u64s(&mut self) -> Result<Vec<u64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.u64()).collect()
    }
    fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compaction_keeps_only_live_ancestors_in_order() {
        // Depth 1: a, b, c (choices 0, 1, 2); depth 2: children of a and c.
        let history = vec![
            (vec![0, 0, 0], vec![0, 1, 2]),
            (vec![0, 2, 2], vec![5, 6, 7]),
        ];
        let t = compact_tree(&history);
        assert_eq!(t[0], (vec![0, 0], vec![0, 2]));
        assert_eq!(t[1], (vec![0, 1, 1], vec![5, 6, 7]));
        // The paths are those of the uncompacted tree.
        let mut a = Vec::new();
        let mut b = Vec::new();
        for y in 0..3 {
            super::super::level::path_of(&history, y, &mut a);
            super::super::level::path_of(&t, y, &mut b);
            assert_eq!(a, b);
        }
    }

    #[test]
    fn a_damaged_file_is_refused_with_a_reason() {
        let s = SavedSearch {
            fingerprint: 7,
            finished: false,
            pass: 2,
            t_pass: 1.5,
            direct: false,
            lb: 1.0,
            inc_path: vec![0, 1],
            inc_cost: 2.0,
            inc_source: "greedy".into(),
            passes: vec![(f64::INFINITY, false)],
            exceeded: vec![1.7],
            counters: vec![10, 20],
            expanded_in_pass: 3,
            generated_in_pass: 6,
            step_work: 1.0,
            solve_work: 0.5,
            level_sizes: vec![2],
            tree: vec![(vec![0, 0], vec![0, 1])],
            open_lb: vec![1.0, 1.25],
            seconds: 0.25,
        };
        let bytes = s.to_bytes();
        assert_eq!(SavedSearch::from_bytes(&bytes).unwrap(), s);
        let mut bad = bytes.clone();
        bad[40] ^= 1;
        assert!(SavedSearch::from_bytes(&bad)
            .unwrap_err()
            .contains("checksum"));
        assert!(SavedSearch::from_bytes(&bytes[..bytes.len() - 3]).is_err());
        assert!(SavedSearch::from_bytes(b"{\"json\": 1}")
            .unwrap_err()
            .contains("header"));
    }
}
