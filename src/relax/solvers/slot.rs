//! One relaxed slot of the first-order method, as both of its update paths
//! (`super::first_order`'s dense one and `super::low_rank`) read it: the
//! slot's free weights and what they sum to, its objective weight `W_k`,
//! and where its weights sit in the variable vector.

use nalgebra::DMatrix;

/// One relaxed slot.
#[derive(Clone, Debug)]
pub(in crate::relax) struct Slot {
    /// `(sensor, lo, hi)` of each free weight, in sensor order.
    pub(in crate::relax) free: Vec<(usize, f64, f64)>,
    /// What the free weights must sum to.
    pub(in crate::relax) rem: f64,
    /// `Σ_{fixed} v G_i` (dense path; empty on the low-rank one).
    pub(in crate::relax) s_fixed: DMatrix<f64>,
    /// `W_k = V_k V_kᵀ`.
    pub(in crate::relax) w: DMatrix<f64>,
    /// Offset of the slot's free weights in the variable vector.
    pub(in crate::relax) off: usize,
}
