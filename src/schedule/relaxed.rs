//! The relaxed convex schedule as schedulers: solve the whole-horizon SDP
//! ([`crate::relax::sdp`]), round its weights to a sequence
//! ([`crate::relax::rounding`]), optionally polish it by exact-cost local
//! search ([`crate::relax::polish`]), and report the certified lower bound.
//!
//! Names (all entity-path safe):
//!
//! | name                          | rounding                                   |
//! |-------------------------------|--------------------------------------------|
//! | `relaxed`                     | the default, see [`DEFAULT`]               |
//! | `relaxed-argmax`              | per-slot argmax                            |
//! | `relaxed-sigma-delta`         | cumulative (sigma-delta) rounding          |
//! | `relaxed-random`              | best of [`RANDOM_SAMPLES`] seeded samples  |
//! | `relaxed-receding`            | receding-horizon re-solves (K solves)      |
//! | `relaxed-best`                | cheapest of argmax, sigma-delta, random    |
//! |                               | (with `-polish`: each polished, cheapest)  |
//! | `relaxed-<rounding>-polish`   | the same, then the local search            |
//! | `relaxed-polish`              | `relaxed-best-polish`                      |
//!
//! Every schedule carries `lower_bound = Some(LB)` and, in `info`:
//! `relaxed_weights` (N × K, sensor rows), `rounding`, `solver_status`,
//! `solver_iterations`, `solve_seconds`, `relaxed_objective` (Clarabel's
//! primal objective), `dual_objective` (the certificate's `−bᵀz̃`),
//! `bound_slack` (dual objective − LB), `rounded_cost` (before polish), and
//! the polish / receding / candidate details of the method used.

use super::{Schedule, ScheduleError, Scheduler, SchedulerOptions};
use crate::problem::{Problem, Selection};
use crate::relax::rounding::{argmax, randomised, receding, sigma_delta};
use crate::relax::sdp::{self, RelaxSpec, SolveSettings};
use crate::relax::{polish, RelaxError};
use serde_json::{json, Map, Value};

/// Samples drawn by randomised rounding.
pub const RANDOM_SAMPLES: usize = 256;

/// Passes of the local search before it stops anyway.
pub const POLISH_PASSES: usize = 100;

/// How a relaxation becomes a sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rounding {
    /// Per-slot argmax.
    Argmax,
    /// Cumulative rounding.
    SigmaDelta,
    /// Best of seeded samples.
    Random,
    /// Receding-horizon re-solves.
    Receding,
    /// The cheapest of argmax, sigma-delta and random.
    Best,
}

impl Rounding {
    /// Name in labels and `info.rounding`.
    pub fn name(self) -> &'static str {
        match self {
            Rounding::Argmax => "argmax",
            Rounding::SigmaDelta => "sigma-delta",
            Rounding::Random => "random",
            Rounding::Receding => "receding",
            Rounding::Best => "best",
        }
    }

    fn parse(s: &str) -> Option<Rounding> {
        Some(match s {
            "argmax" => Rounding::Argmax,
            "sigma-delta" | "sd" => Rounding::SigmaDelta,
            "random" | "randomised" | "randomized" => Rounding::Random,
            "receding" => Rounding::Receding,
            "best" => Rounding::Best,
            _ => return None,
        })
    }
}

/// What `relaxed` means: (rounding, polish) = the multi-start polish.
///
/// Chosen from `examples/relax_roundings.rs` (paper scenario and 3 × 20
/// random problems against brute force): no unpolished rounding is
/// reliable — argmax collapses on the paper (922 % above the bound: the
/// relaxation time-shares S3 ≈ 0.6 against S1, S2 ≈ 0.2 and argmax polls S3
/// only), sigma-delta is the best start on the paper but the worst on the
/// random systems, random rounding the reverse — while every polished
/// variant is within 0.2 % of the optimum on average. Which start polishes
/// best varies from case to case, so the default polishes all three and
/// keeps the cheapest: it is best or tied-best in every table (paper
/// 34.165 vs sliding-d5 34.282), at about twice the cost of one polish,
/// which is small next to the SDP solve. The receding rounding is not in
/// the default: `K` extra solves for no gain after polishing.
pub const DEFAULT: (Rounding, bool) = (Rounding::Best, true);

/// The relaxation followed by one rounding (and maybe the polish).
#[derive(Clone, Debug)]
pub struct Relaxed {
    rounding: Rounding,
    polish: bool,
    seed: u64,
    samples: usize,
    time_limit: Option<f64>,
    label: String,
}

impl Relaxed {
    /// A relaxed scheduler with the given rounding.
    pub fn new(rounding: Rounding, polish: bool, opts: &SchedulerOptions) -> Relaxed {
        let label = match (rounding, polish) {
            (Rounding::Best, true) => "relaxed-polish".to_string(),
            (r, true) => format!("relaxed-{}-polish", r.name()),
            (r, false) => format!("relaxed-{}", r.name()),
        };
        Relaxed {
            rounding,
            polish,
            seed: opts.seed,
            samples: RANDOM_SAMPLES,
            time_limit: opts.time_limit,
            label,
        }
    }

    /// The default, labelled `relaxed`.
    pub fn default_choice(opts: &SchedulerOptions) -> Relaxed {
        let mut r = Relaxed::new(DEFAULT.0, DEFAULT.1, opts);
        r.label = "relaxed".into();
        r
    }

    /// `info.rounding`: e.g. `sigma-delta+polish`.
    fn method(&self) -> String {
        if self.polish {
            format!("{}+polish", self.rounding.name())
        } else {
            self.rounding.name().to_string()
        }
    }
}

/// Parses `relaxed`, `relaxed-<rounding>` and `relaxed-<rounding>-polish`
/// (already lower-cased).
pub fn from_name(name: &str, opts: &SchedulerOptions) -> Result<Box<dyn Scheduler>, ScheduleError> {
    if name == "relaxed" {
        return Ok(Box::new(Relaxed::default_choice(opts)));
    }
    let unknown = || ScheduleError::Unknown(name.to_string());
    let rest = name.strip_prefix("relaxed-").ok_or_else(unknown)?;
    if rest == "polish" {
        return Ok(Box::new(Relaxed::new(Rounding::Best, true, opts)));
    }
    let (base, polish) = match rest.strip_suffix("-polish") {
        Some(b) => (b, true),
        None => (rest, false),
    };
    let rounding = Rounding::parse(base).ok_or_else(unknown)?;
    Ok(Box::new(Relaxed::new(rounding, polish, opts)))
}

fn weights_json(w: &[Vec<f64>]) -> Value {
    Value::Array(w.iter().map(|row| json!(row)).collect())
}

impl Scheduler for Relaxed {
    fn label(&self) -> String {
        self.label.clone()
    }

    fn schedule(&self, problem: &Problem) -> Result<Schedule, ScheduleError> {
        let settings = SolveSettings {
            time_limit: self.time_limit,
            ..SolveSettings::default()
        };
        let relax = sdp::solve(problem, &RelaxSpec::whole(problem), &settings)?;
        let mut info = Map::new();
        // Candidate sequences from the rounding; `best` offers three.
        let cands: Vec<(&'static str, Vec<Selection>)> = match self.rounding {
            Rounding::Argmax => vec![("argmax", argmax::round(problem, &relax))],
            Rounding::SigmaDelta => vec![("sigma-delta", sigma_delta::round(problem, &relax))],
            Rounding::Random => vec![(
                "random",
                randomised::round(problem, &relax, self.samples, self.seed),
            )],
            Rounding::Receding => {
                let r = receding::round(problem, &relax, &settings)?;
                info.insert("receding_solves".into(), json!(r.solves));
                info.insert("receding_fallbacks".into(), json!(r.fallbacks));
                info.insert("receding_seconds".into(), json!(r.seconds));
                info.insert("receding_weights".into(), weights_json(&r.used_weights));
                vec![("receding", r.slots)]
            }
            Rounding::Best => vec![
                ("argmax", argmax::round(problem, &relax)),
                ("sigma-delta", sigma_delta::round(problem, &relax)),
                (
                    "random",
                    randomised::round(problem, &relax, self.samples, self.seed),
                ),
            ],
        };
        // Each candidate is polished when asked (a multi-start local search
        // for `best`: the starts end in different local optima), and the
        // cheapest result is kept; ties keep the earlier candidate.
        let mut results = Vec::with_capacity(cands.len());
        let mut rounded_costs = Map::new();
        let mut polished_costs = Map::new();
        for (name, rounded) in cands {
            let rounded_cost = problem.cost_of(&rounded);
            rounded_costs.insert(name.into(), json!(rounded_cost));
            let (slots, cost, p) = if self.polish {
                let p = polish::polish(problem, rounded, POLISH_PASSES);
                polished_costs.insert(name.into(), json!(p.cost));
                (p.slots.clone(), p.cost, Some(p))
            } else {
                (rounded, rounded_cost, None)
            };
            results.push((name, rounded_cost, slots, cost, p));
        }
        let best = (0..results.len())
            .min_by(|&a, &b| results[a].3.total_cmp(&results[b].3).then(a.cmp(&b)))
            .expect("at least one candidate");
        let (chosen, rounded_cost, slots, cost, p) = results.swap_remove(best);
        if self.rounding == Rounding::Best {
            info.insert("rounding_candidates".into(), Value::Object(rounded_costs));
            if self.polish {
                info.insert("polished_candidates".into(), Value::Object(polished_costs));
            }
            info.insert("rounding_chosen".into(), json!(chosen));
        }
        if let Some(p) = p {
            info.insert("polish_passes".into(), json!(p.passes));
            info.insert("polish_replaces".into(), json!(p.replaces));
            info.insert("polish_swaps".into(), json!(p.swaps));
            info.insert("polish_steps".into(), json!(p.steps));
        }
        let cert = relax.certified_bound(problem, &slots)?;
        // The bound is below the optimum, hence below this schedule's cost;
        // a violation means a bug, and then no bound is better than a wrong one.
        if cert.bound > cost + 1e-9 * cost.abs() {
            return Err(RelaxError::BadData(format!(
                "the certified bound {} exceeds the cost {cost} of the rounded schedule; \
                 this is a bug, please report it with the scenario",
                cert.bound
            ))
            .into());
        }
        info.insert("relaxed_weights".into(), weights_json(&relax.weights));
        info.insert("rounding".into(), json!(self.method()));
        info.insert("solver_status".into(), json!(relax.status));
        info.insert("solver_iterations".into(), json!(relax.iterations));
        info.insert("solve_seconds".into(), json!(relax.seconds));
        info.insert("relaxed_objective".into(), json!(relax.primal_objective));
        info.insert("dual_objective".into(), json!(cert.dual_objective));
        info.insert(
            "bound_slack".into(),
            json!(cert.dual_objective - cert.bound),
        );
        info.insert("rounded_cost".into(), json!(rounded_cost));
        info.insert("sdp_variables".into(), json!(relax.sizes.variables));
        info.insert("sdp_rows".into(), json!(relax.sizes.rows));
        info.insert(
            "sdp_largest_cone".into(),
            json!(relax.sizes.psd_orders.iter().max().copied().unwrap_or(0)),
        );
        Ok(Schedule {
            scheduler: self.label(),
            slots,
            lower_bound: Some(cert.bound),
            info,
        })
    }
}
