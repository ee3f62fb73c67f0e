//! Why a relaxation could not produce a bound, each message saying what to
//! try next. The schedulers turn it into their own failure, with the same
//! message, where they call the relaxation.

/// Failure of the SDP relaxation or of its certificate.
#[derive(Debug, thiserror::Error)]
pub enum RelaxError {
    /// `Q` is singular or too badly conditioned to invert.
    #[error(
        "relaxed: the SDP relaxation needs a positive definite process noise Q, but Q has \
         eigenvalues in [{min:.3e}, {max:.3e}] ({why}). The information-form recursion uses Q⁻¹. \
         Regularising (Q + εI) would not help: more process noise gives larger covariances for \
         every schedule, so the relaxed optimum of the regularised model is not a lower bound \
         for the true one — and no positive definite Q' ⪯ Q exists when Q is singular. \
         Give every state some process noise (e.g. a small diagonal floor in the scenario's Q), \
         rescale the states so Q's eigenvalues span at most {max_cond:.0e}, or use a non-relaxed \
         scheduler (sliding, brute-force)"
    )]
    BadQ {
        /// Smallest eigenvalue of the symmetric part of `Q`.
        min: f64,
        /// Largest eigenvalue.
        max: f64,
        /// "singular", "condition number 3e12 > 1e8", ….
        why: String,
        /// The accepted condition number.
        max_cond: f64,
    },
    /// An objective weight `W_k` is not positive semidefinite.
    #[error(
        "relaxed: objective weight W_{slot} has eigenvalue {min:.3e} < 0 (largest {max:.3e}); \
         the relaxation bounds Σ trace(W_k P_k) only for positive semidefinite W_k. \
         Check the scenario's weight matrix"
    )]
    IndefiniteWeight {
        /// 1-based slot.
        slot: usize,
        /// Smallest eigenvalue.
        min: f64,
        /// Largest eigenvalue.
        max: f64,
    },
    /// A matrix the formulation must factor contains non-finite values or
    /// is not positive definite where it must be.
    #[error("relaxed: {0}")]
    BadData(String),
    /// The solver stopped without status `Solved`; no bound is reported.
    #[error(
        "relaxed: Clarabel stopped with status {status} after {iterations} iterations \
         ({seconds:.2} s); no lower bound is reported from an unsolved problem. {advice}"
    )]
    Solver {
        /// Clarabel's status, e.g. `AlmostSolved`.
        status: String,
        /// Iterations taken.
        iterations: u32,
        /// Wall time of the solve.
        seconds: f64,
        /// What to try.
        advice: &'static str,
    },
    /// The first-order method met a non-finite value or a matrix that is
    /// not positive definite; no bound is reported.
    #[error(
        "relaxed (first-order): {what} at iteration {iterations}; no lower bound is reported. \
         The model's matrices may contain NaN or infinite values, or be too badly scaled \
         (rescale the states); check the scenario"
    )]
    FirstOrder {
        /// What went wrong.
        what: String,
        /// Iterations done before it.
        iterations: u32,
    },
    /// The solver rejected the problem data (a bug in the formulation).
    #[error("relaxed: Clarabel rejected the problem data ({0}); this is a bug, please report it with the scenario")]
    Setup(String),
    /// Weights fixed by the caller are inconsistent.
    #[error("relaxed: {0}")]
    Spec(String),
}
