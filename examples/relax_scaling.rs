//! One-shot timings of the relaxation's solve, where a criterion benchmark
//! would take too long: the paper scenario or random `n = N` systems
//! (`common::random_problem_scaled`, seed 33) at several horizons, printing
//! sizes, solve time, iterations, status, the process's peak memory, the
//! solver's objective and the certified bound, one row per configuration.
//!
//! ```text
//! CARGO_TARGET_DIR=… cargo run --release --example relax_scaling -- sdp 10 40 kkt=qdldl,faer reps=3
//! CARGO_TARGET_DIR=… cargo run --release --example relax_scaling -- sdp paper kkt=qdldl,faer chordal=clique_graph,off
//! CARGO_TARGET_DIR=… cargo run --release --example relax_scaling -- fo 33 40
//! CARGO_TARGET_DIR=… cargo run --release --example relax_scaling -- both 10 40
//! CARGO_TARGET_DIR=… cargo run --release --example relax_scaling -- sdp 10 40 dump=n10.json
//! CARGO_TARGET_DIR=… cargo run --release --example relax_scaling -- kernels 10 20 24 66 reps=3
//! ```
//!
//! * first word: `sdp` (the default, Clarabel), `fo` (the first-order
//!   method) or `both`;
//! * then `paper` (the paper scenario, its own horizon) or `n = N` followed
//!   by the horizons `K1 K2 …`;
//! * `kkt=LIST`: Clarabel's KKT solvers to compare, of `qdldl`, `faer`,
//!   `auto` (default: the project's default, [`SolveSettings::default`]);
//! * `chordal=LIST`: Clarabel's chordal decomposition, of `clique_graph`,
//!   `parent_child`, `none` (decompose, no merging) and `off` (default: the
//!   project's default); the older single flags `nochordal`, `parent_child`,
//!   `nomerge` still work;
//! * `refine=LIST`: Clarabel's iterative refinement, of `always`,
//!   `fallback` and `never` ([`Refinement`]; default: the project's default);
//! * `reps=R`: median wall and CPU time of `R` solves per configuration,
//!   the configurations interleaved (rep 1 of each, then rep 2 of each, …)
//!   so that a change in the machine's load hits them alike;
//! * `verbose`: the solver's log, Clarabel's timer table (setup: chordal
//!   decomposition, equilibration, KKT ordering and symbolic factorisation;
//!   per iteration: cone scaling, KKT update and factorisation, KKT solves)
//!   and the KKT's and its factor's nonzeros;
//! * `kernels D1 D2 …`: instead of solving, times the eight BLAS/LAPACK
//!   symbols Clarabel's PSD cones call, with Clarabel's arguments, on
//!   random `D × D` matrices (median ns per call of `reps` rounds), through
//!   whichever provider is linked (`src/relax/lapack/`, or OpenBLAS under
//!   `--features openblas`);
//! * `dump=FILE.json`: writes, per case, the problem (`A`, `Q`, `P0`, the
//!   whitened sensor rows `L⁻¹H` with `R = LLᵀ` per sensor, `K`, `s`) and
//!   each configuration's median wall time, iterations, objective and
//!   bound, for `benches/cvxpy_relax.py`.
//!
//! The bound column is the certified lower bound (against the round-robin
//! schedule as incumbent), `objective` the solver's primal objective. Peak
//! memory is the process's high-water mark: run one size per process for a
//! clean figure.

#[path = "../tests/common/mod.rs"]
mod common;

use gridpoll::model::problem::Problem;
use gridpoll::relax::solvers::solve;
use gridpoll::relax::spec::{KktSolver, Refinement, RelaxSpec, SolveSettings, Solver};
use serde_json::json;

/// CPU seconds (user + system) this process has used so far (Linux
/// `/proc/self/stat`, assuming the usual 100 clock ticks per second): on a
/// shared machine wall time overstates the solver's cost.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime, stime are 14, 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Peak resident memory of this process in MiB (Linux `VmHWM`).
fn peak_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn usage(why: &str) -> ! {
    eprintln!("relax_scaling: {why}");
    eprintln!(
        "usage: relax_scaling [sdp|fo|both] (paper | N K1 [K2 …]) [kkt=qdldl,faer,auto] \
         [chordal=clique_graph,parent_child,none,off] [reps=R] [verbose] [dump=FILE.json]"
    );
    std::process::exit(2);
}

fn parse_kkt(name: &str) -> KktSolver {
    match name {
        "qdldl" => KktSolver::Qdldl,
        "faer" => KktSolver::Faer,
        "auto" => KktSolver::Auto,
        other => usage(&format!("kkt: unknown solver {other:?}")),
    }
}

fn parse_chordal(name: &str) -> Option<&'static str> {
    match name {
        "clique_graph" => Some("clique_graph"),
        "parent_child" => Some("parent_child"),
        "none" => Some("none"),
        "off" => None,
        other => usage(&format!("chordal: unknown setting {other:?}")),
    }
}

fn parse_refine(name: &str) -> Refinement {
    match name {
        "always" => Refinement::Always,
        "fallback" => Refinement::Fallback,
        "never" => Refinement::Never,
        other => usage(&format!("refine: unknown setting {other:?}")),
    }
}

fn refine_name(r: Refinement) -> &'static str {
    match r {
        Refinement::Always => "always",
        Refinement::Fallback => "fallback",
        Refinement::Never => "never",
    }
}

fn chordal_name(c: Option<&str>) -> &str {
    c.unwrap_or("off")
}

/// The problem's data as `benches/cvxpy_relax.py` reads it (row-major
/// lists of rows; one list of whitened rows per sensor).
fn problem_json(p: &Problem) -> serde_json::Value {
    let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|r| (0..m.ncols()).map(|c| m[(r, c)]).collect())
            .collect()
    };
    json!({
        "n": p.n(),
        "horizon": p.horizon(),
        "slots_per_step": p.slots_per_step,
        "A": rows(&p.model.a),
        "Q": rows(&p.model.q),
        "P0": rows(p.p0()),
        "sensors": p.model.sensors.iter().map(|s| rows(&s.h_white)).collect::<Vec<_>>(),
    })
}

/// One configuration of the comparison.
#[derive(Clone, Copy)]
struct Config {
    solver: Solver,
    kkt: KktSolver,
    chordal: Option<&'static str>,
    refinement: Refinement,
}

fn main() {
    let raw: Vec<String> = std::env::args().skip(1).collect();
    if raw.first().map(String::as_str) == Some("kernels") {
        let sizes: Vec<usize> = raw.iter().filter_map(|a| a.parse().ok()).collect();
        let reps = raw
            .iter()
            .find_map(|a| a.strip_prefix("reps="))
            .map(|r| r.parse().unwrap_or_else(|_| usage("reps: not a number")))
            .unwrap_or(3);
        if sizes.is_empty() {
            usage("kernels: give at least one matrix order");
        }
        kernels::run(&sizes, reps);
        return;
    }
    let solvers: Vec<Solver> = match raw.first().map(String::as_str) {
        Some("fo") => vec![Solver::FirstOrder],
        Some("both") => vec![Solver::Clarabel, Solver::FirstOrder],
        _ => vec![Solver::Clarabel],
    };
    let defaults = SolveSettings::default();
    let value = |key: &str| raw.iter().find_map(|a| a.strip_prefix(key));
    let kkts: Vec<KktSolver> = value("kkt=")
        .map(|l| l.split(',').map(parse_kkt).collect())
        .unwrap_or_else(|| vec![defaults.kkt]);
    let chordals: Vec<Option<&'static str>> = if let Some(l) = value("chordal=") {
        l.split(',').map(parse_chordal).collect()
    } else if raw.iter().any(|a| a == "nochordal") {
        vec![None]
    } else if raw.iter().any(|a| a == "parent_child") {
        vec![Some("parent_child")]
    } else if raw.iter().any(|a| a == "nomerge") {
        vec![Some("none")]
    } else {
        vec![defaults.chordal]
    };
    let refines: Vec<Refinement> = value("refine=")
        .map(|l| l.split(',').map(parse_refine).collect())
        .unwrap_or_else(|| vec![defaults.refinement]);
    let reps: usize = value("reps=")
        .map(|r| r.parse().unwrap_or_else(|_| usage("reps: not a number")))
        .unwrap_or(1)
        .max(1);
    let verbose = raw.iter().any(|a| a == "verbose");
    let dump = value("dump=").map(std::path::PathBuf::from);

    let paper = raw.iter().any(|a| a == "paper");
    let args: Vec<usize> = raw.iter().filter_map(|a| a.parse().ok()).collect();
    let cases: Vec<(String, Problem)> = if paper {
        let p = common::paper()
            .problem()
            .expect("the paper scenario is valid");
        vec![("paper".into(), p)]
    } else {
        let Some((&n, horizons)) = args.split_first() else {
            usage("give `paper` or N and at least one horizon");
        };
        if horizons.is_empty() {
            usage("give at least one horizon after N");
        }
        horizons
            .iter()
            .map(|&k| (n.to_string(), common::random_problem_scaled(33, n, n, k)))
            .collect()
    };

    let mut configs = Vec::new();
    for &solver in &solvers {
        if solver == Solver::FirstOrder {
            configs.push(Config {
                solver,
                kkt: defaults.kkt,
                chordal: defaults.chordal,
                refinement: defaults.refinement,
            });
            continue;
        }
        for &kkt in &kkts {
            for &chordal in &chordals {
                for &refinement in &refines {
                    configs.push(Config {
                        solver,
                        kkt,
                        chordal,
                        refinement,
                    });
                }
            }
        }
    }

    println!("| solver | kkt | chordal | refine | n = N | K | variables | rows | nnz(A) | largest cone | status | iterations | wall s | CPU s | peak MiB | objective | bound |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut dumped = Vec::new();
    for (label, p) in &cases {
        let k = p.horizon();
        let spec = RelaxSpec::whole(p);
        // Round robin as the certificate's incumbent (any schedule will do).
        let rr: Vec<Vec<usize>> = (0..k)
            .map(|j| p.choices(j)[j % p.choices(j).len()].clone())
            .collect();
        let settings: Vec<SolveSettings> = configs
            .iter()
            .map(|c| SolveSettings {
                solver: c.solver,
                kkt: c.kkt,
                chordal: c.chordal,
                refinement: c.refinement,
                verbose,
                max_iter: 200,
                ..SolveSettings::default()
            })
            .collect();
        let mut walls = vec![Vec::new(); configs.len()];
        let mut cpus = vec![Vec::new(); configs.len()];
        let mut results: Vec<Option<_>> = (0..configs.len()).map(|_| None).collect();
        for _ in 0..reps {
            for (i, st) in settings.iter().enumerate() {
                let t = std::time::Instant::now();
                let cpu0 = cpu_seconds().unwrap_or(f64::NAN);
                results[i] = Some(solve(p, &spec, st));
                walls[i].push(t.elapsed().as_secs_f64());
                cpus[i].push(cpu_seconds().unwrap_or(f64::NAN) - cpu0);
            }
        }
        let mut runs = Vec::new();
        for (i, c) in configs.iter().enumerate() {
            let res = results[i].take().expect("reps ≥ 1");
            let (secs, cpu) = (median(&mut walls[i]), median(&mut cpus[i]));
            let (kkt, chordal, refine) = match c.solver {
                Solver::FirstOrder => ("–", "–", "–"),
                _ => (
                    c.kkt.clarabel_name(),
                    chordal_name(c.chordal),
                    refine_name(c.refinement),
                ),
            };
            match res {
                Ok(r) => {
                    let bound = r.certified_bound(p, &rr).map(|c| c.bound);
                    let bound_text = match &bound {
                        Ok(b) => format!("{b:.10e}"),
                        Err(e) => format!("error: {e}"),
                    };
                    println!(
                        "| {} | {kkt} | {chordal} | {refine} | {label} | {k} | {} | {} | {} | {} | {} | {} | {secs:.3} | {cpu:.2} | {:.0} | {:.10e} | {bound_text} |",
                        r.solver,
                        r.sizes.variables,
                        r.sizes.rows,
                        r.sizes.nonzeros,
                        r.sizes.psd_orders.iter().max().copied().unwrap_or(0),
                        r.status,
                        r.iterations,
                        peak_mib().unwrap_or(f64::NAN),
                        r.primal_objective,
                    );
                    runs.push(json!({
                        "solver": r.solver,
                        "kkt": kkt,
                        "chordal": chordal,
                        "refine": refine,
                        "wall_s_median": secs,
                        "iterations": r.iterations,
                        "objective": r.primal_objective,
                        "bound": bound.ok(),
                    }));
                }
                Err(e) => println!(
                    "| {:?} | {kkt} | {chordal} | {refine} | {label} | {k} | – | – | – | – | error: {e} | – | {secs:.3} | {cpu:.2} | {:.0} | – | – |",
                    c.solver,
                    peak_mib().unwrap_or(f64::NAN)
                ),
            }
        }
        dumped.push(json!({"case": label, "problem": problem_json(p), "runs": runs}));
    }
    if let Some(path) = dump {
        let text = serde_json::to_string_pretty(&dumped).expect("JSON values serialise");
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("relax_scaling: dump={}: {e}", path.display());
            std::process::exit(1);
        }
    }
}

/// `kernels` mode: the BLAS/LAPACK calls of Clarabel's PSD cone
/// (`psdtrianglecone.rs`: two Cholesky factors, the SVD of `L2ᵀL1`, the
/// products forming `R`, `R⁻¹` and `RRᵀ`; `dsyevr` for step lengths and
/// projections; `dpotrs` in the chordal dual completion), timed one symbol
/// at a time through the Fortran ABI.
mod kernels {
    use std::ffi::{c_char, c_int};
    use std::hint::black_box;
    use std::time::Instant;

    // Declared here rather than imported so the same code times whichever
    // provider the build links (the crate's shims or the system OpenBLAS).
    unsafe extern "C" {
        fn dgemm_(
            ta: *const c_char,
            tb: *const c_char,
            m: *const c_int,
            n: *const c_int,
            k: *const c_int,
            alpha: *const f64,
            a: *const f64,
            lda: *const c_int,
            b: *const f64,
            ldb: *const c_int,
            beta: *const f64,
            c: *mut f64,
            ldc: *const c_int,
        );
        fn dsyrk_(
            uplo: *const c_char,
            trans: *const c_char,
            n: *const c_int,
            k: *const c_int,
            alpha: *const f64,
            a: *const f64,
            lda: *const c_int,
            beta: *const f64,
            c: *mut f64,
            ldc: *const c_int,
        );
        fn dsyr2k_(
            uplo: *const c_char,
            trans: *const c_char,
            n: *const c_int,
            k: *const c_int,
            alpha: *const f64,
            a: *const f64,
            lda: *const c_int,
            b: *const f64,
            ldb: *const c_int,
            beta: *const f64,
            c: *mut f64,
            ldc: *const c_int,
        );
        fn dpotrf_(
            uplo: *const c_char,
            n: *const c_int,
            a: *mut f64,
            lda: *const c_int,
            info: *mut c_int,
        );
        fn dpotrs_(
            uplo: *const c_char,
            n: *const c_int,
            nrhs: *const c_int,
            a: *const f64,
            lda: *const c_int,
            b: *mut f64,
            ldb: *const c_int,
            info: *mut c_int,
        );
        fn dsyevr_(
            jobz: *const c_char,
            range: *const c_char,
            uplo: *const c_char,
            n: *const c_int,
            a: *mut f64,
            lda: *const c_int,
            vl: *const f64,
            vu: *const f64,
            il: *const c_int,
            iu: *const c_int,
            abstol: *const f64,
            m: *mut c_int,
            w: *mut f64,
            z: *mut f64,
            ldz: *const c_int,
            isuppz: *mut c_int,
            work: *mut f64,
            lwork: *const c_int,
            iwork: *mut c_int,
            liwork: *const c_int,
            info: *mut c_int,
        );
        fn dgesdd_(
            jobz: *const c_char,
            m: *const c_int,
            n: *const c_int,
            a: *mut f64,
            lda: *const c_int,
            s: *mut f64,
            u: *mut f64,
            ldu: *const c_int,
            vt: *mut f64,
            ldvt: *const c_int,
            work: *mut f64,
            lwork: *const c_int,
            iwork: *mut c_int,
            info: *mut c_int,
        );
        fn dgesvd_(
            jobu: *const c_char,
            jobvt: *const c_char,
            m: *const c_int,
            n: *const c_int,
            a: *mut f64,
            lda: *const c_int,
            s: *mut f64,
            u: *mut f64,
            ldu: *const c_int,
            vt: *mut f64,
            ldvt: *const c_int,
            work: *mut f64,
            lwork: *const c_int,
            info: *mut c_int,
        );
    }

    /// SplitMix64 in `[-1, 1)`: reproducible inputs without an RNG crate.
    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
        fn matrix(&mut self, d: usize) -> Vec<f64> {
            (0..d * d).map(|_| self.uniform()).collect()
        }
    }

    /// `G Gᵀ + d·I`, column-major: comfortably positive definite.
    fn spd(rng: &mut Rng, d: usize) -> Vec<f64> {
        let g = rng.matrix(d);
        let mut a = vec![0.0; d * d];
        for j in 0..d {
            for i in 0..d {
                a[j * d + i] = (0..d).map(|k| g[k * d + i] * g[k * d + j]).sum::<f64>()
                    + if i == j { d as f64 } else { 0.0 };
            }
        }
        a
    }

    /// Median over `reps` rounds of the mean ns per call of `f`, each round
    /// long enough (≈ 50 ms) for the clock's resolution not to matter.
    fn time(reps: usize, mut f: impl FnMut()) -> f64 {
        f();
        let t = Instant::now();
        let mut calls = 0u64;
        while t.elapsed().as_secs_f64() < 0.01 {
            f();
            calls += 1;
        }
        let per_round = (calls * 5).max(1);
        let mut v: Vec<f64> = (0..reps)
            .map(|_| {
                let t = Instant::now();
                for _ in 0..per_round {
                    f();
                }
                t.elapsed().as_secs_f64() * 1e9 / per_round as f64
            })
            .collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    pub fn run(sizes: &[usize], reps: usize) {
        gridpoll::relax::lapack::ensure_linked();
        let ch = |c: u8| c as c_char;
        println!("| routine (Clarabel's call) | d | ns per call |");
        println!("|---|---|---|");
        for &d in sizes {
            let mut rng = Rng(d as u64);
            let n = d as c_int;
            let (a, b) = (rng.matrix(d), rng.matrix(d));
            let s = spd(&mut rng, d);
            let mut c = vec![0.0; d * d];
            let mut info: c_int = 0;
            let (one, zero, half) = (1.0f64, 0.0f64, 0.5f64);
            let row = |name: &str, ns: f64| println!("| {name} | {d} | {ns:.0} |");
            for (ta, tb) in [(b'N', b'N'), (b'T', b'N'), (b'N', b'T')] {
                let ns = time(reps, || unsafe {
                    dgemm_(
                        &ch(ta),
                        &ch(tb),
                        &n,
                        &n,
                        &n,
                        &one,
                        a.as_ptr(),
                        &n,
                        b.as_ptr(),
                        &n,
                        &zero,
                        c.as_mut_ptr(),
                        &n,
                    );
                    black_box(&c);
                });
                row(&format!("dgemm {}{}", ta as char, tb as char), ns);
            }
            let ns = time(reps, || unsafe {
                dsyrk_(
                    &ch(b'U'),
                    &ch(b'N'),
                    &n,
                    &n,
                    &one,
                    a.as_ptr(),
                    &n,
                    &zero,
                    c.as_mut_ptr(),
                    &n,
                );
                black_box(&c);
            });
            row("dsyrk UN", ns);
            let ns = time(reps, || unsafe {
                dsyr2k_(
                    &ch(b'U'),
                    &ch(b'N'),
                    &n,
                    &n,
                    &half,
                    a.as_ptr(),
                    &n,
                    b.as_ptr(),
                    &n,
                    &zero,
                    c.as_mut_ptr(),
                    &n,
                );
                black_box(&c);
            });
            row("dsyr2k UN", ns);
            let mut f = s.clone();
            let ns = time(reps, || unsafe {
                f.copy_from_slice(&s);
                dpotrf_(&ch(b'L'), &n, f.as_mut_ptr(), &n, &mut info);
                black_box(&f);
            });
            row("dpotrf L (with copy-in)", ns);
            assert_eq!(info, 0, "dpotrf failed on an SPD matrix");
            let ns = time(reps, || unsafe {
                c.copy_from_slice(&b);
                dpotrs_(
                    &ch(b'L'),
                    &n,
                    &n,
                    f.as_ptr(),
                    &n,
                    c.as_mut_ptr(),
                    &n,
                    &mut info,
                );
                black_box(&c);
            });
            row("dpotrs L, d rhs (with copy-in)", ns);
            // dsyevr after the workspace query, as Clarabel's EigEngine does.
            let (mut w, mut z) = (vec![0.0; d], vec![0.0; d * d]);
            let mut isuppz = vec![0 as c_int; 2 * d];
            let (mut work, mut iwork) = (vec![0.0; 26 * d + 1], vec![0 as c_int; 10 * d + 1]);
            let (lwork, liwork) = (work.len() as c_int, iwork.len() as c_int);
            for jobz in [b'N', b'V'] {
                let mut m: c_int = 0;
                let ns = time(reps, || unsafe {
                    f.copy_from_slice(&s);
                    dsyevr_(
                        &ch(jobz),
                        &ch(b'A'),
                        &ch(b'U'),
                        &n,
                        f.as_mut_ptr(),
                        &n,
                        &zero,
                        &zero,
                        &0,
                        &0,
                        &-1.0,
                        &mut m,
                        w.as_mut_ptr(),
                        z.as_mut_ptr(),
                        &n,
                        isuppz.as_mut_ptr(),
                        work.as_mut_ptr(),
                        &lwork,
                        iwork.as_mut_ptr(),
                        &liwork,
                        &mut info,
                    );
                    black_box(&w);
                });
                row(&format!("dsyevr {}AU (with copy-in)", jobz as char), ns);
                assert_eq!((info, m), (0, n), "dsyevr failed");
            }
            let (mut sv, mut u, mut vt) = (vec![0.0; d], vec![0.0; d * d], vec![0.0; d * d]);
            let mut query = [0.0f64];
            let mut iw = vec![0 as c_int; 8 * d];
            unsafe {
                dgesdd_(
                    &ch(b'S'),
                    &n,
                    &n,
                    f.as_mut_ptr(),
                    &n,
                    sv.as_mut_ptr(),
                    u.as_mut_ptr(),
                    &n,
                    vt.as_mut_ptr(),
                    &n,
                    query.as_mut_ptr(),
                    &-1,
                    iw.as_mut_ptr(),
                    &mut info,
                );
            }
            let mut work = vec![0.0; query[0] as usize];
            let lwork = work.len() as c_int;
            let ns = time(reps, || unsafe {
                f.copy_from_slice(&a);
                dgesdd_(
                    &ch(b'S'),
                    &n,
                    &n,
                    f.as_mut_ptr(),
                    &n,
                    sv.as_mut_ptr(),
                    u.as_mut_ptr(),
                    &n,
                    vt.as_mut_ptr(),
                    &n,
                    work.as_mut_ptr(),
                    &lwork,
                    iw.as_mut_ptr(),
                    &mut info,
                );
                black_box(&sv);
            });
            row("dgesdd S (with copy-in)", ns);
            assert_eq!(info, 0, "dgesdd failed");
            unsafe {
                dgesvd_(
                    &ch(b'S'),
                    &ch(b'S'),
                    &n,
                    &n,
                    f.as_mut_ptr(),
                    &n,
                    sv.as_mut_ptr(),
                    u.as_mut_ptr(),
                    &n,
                    vt.as_mut_ptr(),
                    &n,
                    query.as_mut_ptr(),
                    &-1,
                    &mut info,
                );
            }
            let mut work = vec![0.0; query[0] as usize];
            let lwork = work.len() as c_int;
            let ns = time(reps, || unsafe {
                f.copy_from_slice(&a);
                dgesvd_(
                    &ch(b'S'),
                    &ch(b'S'),
                    &n,
                    &n,
                    f.as_mut_ptr(),
                    &n,
                    sv.as_mut_ptr(),
                    u.as_mut_ptr(),
                    &n,
                    vt.as_mut_ptr(),
                    &n,
                    work.as_mut_ptr(),
                    &lwork,
                    &mut info,
                );
                black_box(&sv);
            });
            row("dgesvd SS (with copy-in)", ns);
            assert_eq!(info, 0, "dgesvd failed");
        }
    }
}
