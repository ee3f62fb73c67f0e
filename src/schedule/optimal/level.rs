//! One level of the schedule tree as the search keeps it: the nodes at one
//! depth, in lexicographic order of their paths, as parallel arrays.

/// [`Level::model`] of a node without a solved ancestor.
pub(super) const NO_MODEL: u32 = u32::MAX;

/// The nodes kept at one depth.
#[derive(Default)]
pub(super) struct Level {
    /// Planning states, `stride` numbers each.
    pub states: Vec<f64>,
    pub stride: usize,
    /// Cost of the slots so far.
    pub cost: Vec<f64>,
    /// Proven lower bound on the total cost of every schedule through the node.
    pub lb: Vec<f64>,
    /// Index of the parent in the previous level and choice taken.
    pub parent: Vec<u32>,
    pub choice: Vec<u32>,
    /// The nearest ancestor (or the node itself) whose tail relaxation was
    /// solved, for the linear bound of its descendants: an index into the
    /// search's solved models, [`NO_MODEL`] for none.
    pub model: Vec<u32>,
    /// The running linear bound on the total cost (`−∞` without a model).
    pub lin: Vec<f64>,
    /// Prior information `J = (A P Aᵀ + Q)⁻¹` of each node (`n²` each) for
    /// the cuts, when they are used; empty otherwise.
    pub info: Vec<f64>,
    pub info_len: usize,
    /// Whether the node's own tail relaxation was solved.
    pub solved: Vec<bool>,
}

impl Level {
    /// An empty level of states of length `stride`, with `info_len`
    /// numbers of prior information per node (0 without cuts).
    pub fn new(stride: usize, info_len: usize) -> Level {
        Level {
            stride,
            info_len,
            ..Level::default()
        }
    }

    pub fn len(&self) -> usize {
        self.cost.len()
    }

    pub fn state(&self, x: usize) -> &[f64] {
        &self.states[x * self.stride..(x + 1) * self.stride]
    }

    pub fn info_of(&self, x: usize) -> &[f64] {
        &self.info[x * self.info_len..(x + 1) * self.info_len]
    }

    /// Appends the nodes of `other` (a later part of the same level).
    pub fn append(&mut self, mut other: Level) {
        self.states.append(&mut other.states);
        self.cost.append(&mut other.cost);
        self.lb.append(&mut other.lb);
        self.parent.append(&mut other.parent);
        self.choice.append(&mut other.choice);
        self.model.append(&mut other.model);
        self.lin.append(&mut other.lin);
        self.info.append(&mut other.info);
        self.solved.append(&mut other.solved);
    }

    /// Bytes one node takes.
    pub fn node_bytes(stride: usize, info_len: usize) -> u64 {
        (8 * (stride + info_len + 4) + 24) as u64
    }

    /// Keeps the nodes of `mask`, in order.
    pub fn retain(&mut self, mask: &[bool]) {
        let (sl, il) = (self.stride, self.info_len);
        let mut w = 0;
        for (r, &keep) in mask.iter().enumerate() {
            if keep {
                if w != r {
                    self.states.copy_within(r * sl..(r + 1) * sl, w * sl);
                    if il > 0 {
                        self.info.copy_within(r * il..(r + 1) * il, w * il);
                    }
                    self.cost[w] = self.cost[r];
                    self.lb[w] = self.lb[r];
                    self.parent[w] = self.parent[r];
                    self.choice[w] = self.choice[r];
                    self.model[w] = self.model[r];
                    self.lin[w] = self.lin[r];
                    self.solved[w] = self.solved[r];
                }
                w += 1;
            }
        }
        self.states.truncate(w * sl);
        self.info.truncate(w * il);
        self.cost.truncate(w);
        self.lb.truncate(w);
        self.parent.truncate(w);
        self.choice.truncate(w);
        self.model.truncate(w);
        self.lin.truncate(w);
        self.solved.truncate(w);
    }
}

/// The choice indices of node `y` of the deepest level in `history`
/// (per level: parent index and choice of every kept node).
pub(super) fn path_of(history: &[(Vec<u32>, Vec<u32>)], y: usize, out: &mut Vec<usize>) {
    out.clear();
    let mut y = y;
    for (parent, choice) in history.iter().rev() {
        out.push(choice[y] as usize);
        y = parent[y] as usize;
    }
    out.reverse();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_follow_parent_pointers() {
        // Depth 1: nodes (choice 0), (choice 2); depth 2: children of node 1.
        let history = vec![(vec![0, 0], vec![0, 2]), (vec![1, 1, 0], vec![0, 1, 2])];
        let mut out = Vec::new();
        path_of(&history, 1, &mut out);
        assert_eq!(out, vec![2, 1]);
        path_of(&history, 2, &mut out);
        assert_eq!(out, vec![0, 2]);
    }

    #[test]
    fn level_retain_keeps_order() {
        let mut l = Level::new(1, 1);
        for v in [1.0, 2.0, 3.0] {
            l.states.push(v);
            l.info.push(10.0 * v);
            l.cost.push(v);
            l.lb.push(v);
            l.parent.push(v as u32);
            l.choice.push(4 + v as u32);
            l.model.push(NO_MODEL);
            l.lin.push(f64::NEG_INFINITY);
            l.solved.push(false);
        }
        l.retain(&[true, false, true]);
        assert_eq!(l.states, vec![1.0, 3.0]);
        assert_eq!(l.info, vec![10.0, 30.0]);
        assert_eq!(l.choice, vec![5, 7]);
    }
}
