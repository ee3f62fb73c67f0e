//! The two backends that solve a relaxation, one file each behind one
//! [`solve`], chosen by [`SolveSettings::solver`](super::spec::SolveSettings):
//! [`sdp`] builds the SDP in Clarabel's conic form and runs its interior-point
//! method; [`first_order`] minimises the same relaxation over the weights
//! alone at `O(K n³)` per iteration (Clarabel's KKT systems grow with the
//! `2n`-order cones and take minutes per iteration at `n = 33`). Both return
//! the same [`Relaxation`] with a certified bound.

pub mod first_order;
pub mod low_rank;
pub mod sdp;
mod slot;

use super::spec::{RelaxSpec, Relaxation, SolveSettings, Solver};
use super::RelaxError;
use crate::model::problem::Problem;

/// Solves the relaxation of `spec` with the backend `settings` choose for
/// `problem` ([`SolveSettings::solver_for`]).
pub fn solve(
    problem: &Problem,
    spec: &RelaxSpec,
    settings: &SolveSettings,
) -> Result<Relaxation, RelaxError> {
    match settings.solver_for(problem) {
        Solver::FirstOrder => first_order::solve(problem, spec, settings),
        Solver::Auto | Solver::Clarabel => sdp::solve(problem, spec, settings),
    }
}

/// [`solve`], the first-order method starting near the weights `warm`
/// (`warm[i][j]`: sensor `i`, slot `first_slot + j`); Clarabel's
/// interior-point method has no use for a start and ignores it.
pub fn solve_from(
    problem: &Problem,
    spec: &RelaxSpec,
    settings: &SolveSettings,
    warm: Option<&[Vec<f64>]>,
) -> Result<Relaxation, RelaxError> {
    match settings.solver_for(problem) {
        Solver::FirstOrder => first_order::solve_from(problem, spec, settings, warm, None),
        Solver::Auto | Solver::Clarabel => sdp::solve(problem, spec, settings),
    }
}
