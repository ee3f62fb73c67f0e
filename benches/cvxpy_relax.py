#!/usr/bin/env python3
"""The relaxation's SDP through cvxpy + Clarabel's Python build, timed side by
side with gridpoll's Rust path (examples/relax_scaling.rs).

What it builds: the whole-horizon SDP relaxation of src/relax/sdp.rs's module
doc (information form, trace objective, every sensor available, s sensors per
slot), written here from that formulation in cvxpy, not translated from the
Rust code:

    k = 1:   (A P0 A' + Q)^-1 + S_1 - X_1  >= 0                      order n
    k >= 2:  [[X_{k-1} + A'Q^-1 A, A'Q^-1], [Q^-1 A, Q^-1 + S_k - X_k]] >= 0
    all k:   [[T_k, I], [I, X_k]] >= 0
    minimise sum_k trace(T_k),  S_k = sum_i pi_ik G_i,  G_i = Hw_i' Hw_i,
    0 <= pi_ik (<= 1 where sum_i pi_ik = s does not imply it), sum_i pi_ik = s.

The problem data (A, Q, P0, the whitened rows Hw_i = L_i^-1 H_i with
R_i = L_i L_i', K, s) and the Rust run's objective come from a dump written by
the Rust example, so both sides solve the same numbers:

    CARGO_TARGET_DIR=... cargo build --release --example relax_scaling
    EX=$CARGO_TARGET_DIR/release/examples/relax_scaling
    $EX sdp 10 40 dump=n10.json          # or: $EX sdp paper dump=paper.json
    python3 benches/cvxpy_relax.py n10.json --reps 3 --example "$EX sdp 10 40"

It checks that cvxpy reaches the Rust objective to solver tolerance (exit 1
if the relative difference exceeds --rtol), then prints, per repetition and as
medians: cvxpy end to end (problem construction + cvxpy compilation + solve,
wall), the part inside Clarabel (its own solve_time: setup + iterations), the
cvxpy compilation alone, and, with --example, the wall time the Rust example
reports for the same SDP (build + Clarabel setup + solve, in process), the
repetitions interleaved so a change of machine load hits both alike. CPU
seconds (all threads of each process) are printed beside the wall times: on
a loaded machine they are the steadier comparison.

Needs: pip install cvxpy==1.9.3 clarabel==0.11.1 (the versions measured).
"""

import argparse
import json
import shlex
import statistics
import subprocess
import sys
import time

import clarabel
import cvxpy as cp
import numpy as np


def build(d):
    """The SDP of the module doc for the problem dump `d` (a cvxpy Problem)."""
    n, K, s = d["n"], d["horizon"], d["slots_per_step"]
    A, Q, P0 = (np.array(d[k], dtype=float) for k in ("A", "Q", "P0"))
    G = [np.array(h, dtype=float).T @ np.array(h, dtype=float) for h in d["sensors"]]
    N = len(G)
    sym = lambda M: (M + M.T) / 2
    Qi = sym(np.linalg.inv(sym(Q)))
    prior_info = sym(np.linalg.inv(sym(A @ sym(P0) @ A.T) + sym(Q)))
    AtQi = A.T @ Qi
    AtQiA = sym(AtQi @ A)
    I = np.eye(n)
    pi = cp.Variable((N, K))
    X = [cp.Variable((n, n), symmetric=True) for _ in range(K)]
    T = [cp.Variable((n, n), symmetric=True) for _ in range(K)]
    cons = [pi >= 0, cp.sum(pi, axis=0) == s]
    if s > 1:  # with s = 1 the sum already implies pi <= 1
        cons.append(pi <= 1)
    for k in range(K):
        S = sum(pi[i, k] * G[i] for i in range(N))
        if k == 0:
            cons.append(prior_info + S - X[0] >> 0)
        else:
            cons.append(cp.bmat([[X[k - 1] + AtQiA, AtQi], [AtQi.T, Qi + S - X[k]]]) >> 0)
        cons.append(cp.bmat([[T[k], I], [I, X[k]]]) >> 0)
    return cp.Problem(cp.Minimize(sum(cp.trace(t) for t in T)), cons)


def cvxpy_run(d):
    t0, c0 = time.perf_counter(), time.process_time()
    prob = build(d)
    prob.solve(solver=cp.CLARABEL)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "status": prob.status,
        "objective": prob.value,
        "end_to_end_s": wall,
        "cpu_s": cpu,
        "solver_s": prob.solver_stats.solve_time,
        "compile_s": prob.compilation_time,
        "iterations": prob.solver_stats.num_iters,
    }


def rust_run(cmd):
    """Runs the Rust example once (reps=1) and returns its first table row's
    wall seconds and objective."""
    out = subprocess.run(shlex.split(cmd) + ["reps=1"], capture_output=True, text=True, check=True)
    rows = [l for l in out.stdout.splitlines() if l.startswith("| clarabel")]
    if not rows:
        sys.exit(f"cvxpy_relax: no clarabel row in the example's output:\n{out.stdout}{out.stderr}")
    f = [c.strip() for c in rows[0].strip("|").split("|")]
    # Columns: solver kkt chordal refine n K variables rows nnz cone status iterations wall cpu peak
    # objective bound
    return {"wall_s": float(f[12]), "cpu_s": float(f[13]), "objective": float(f[15]), "iterations": int(f[11])}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dump", help="JSON written by relax_scaling dump=FILE")
    ap.add_argument("--case", type=int, default=0, help="which case of the dump (default 0)")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--rtol", type=float, default=1e-6, help="allowed relative objective difference")
    ap.add_argument("--example", help="relax_scaling command line to time side by side")
    a = ap.parse_args()
    case = json.load(open(a.dump))[a.case]
    d, rust_obj = case["problem"], case["runs"][0]["objective"]
    print(f"cvxpy {cp.__version__}, clarabel (Python) {clarabel.__version__}, numpy {np.__version__}; "
          f"case {case['case']}, n = {d['n']}, N = {len(d['sensors'])}, K = {d['horizon']}")
    runs, rust = [], []
    for r in range(a.reps):
        c = cvxpy_run(d)
        runs.append(c)
        line = (f"rep {r + 1}: cvxpy {c['status']} obj {c['objective']:.10e} ({c['iterations']} it): "
                f"end to end {c['end_to_end_s']:.3f} s ({c['cpu_s']:.2f} s CPU), "
                f"in Clarabel {c['solver_s']:.3f} s, compile {c['compile_s']:.3f} s")
        if a.example:
            rr = rust_run(a.example)
            rust.append(rr)
            line += f" | rust {rr['wall_s']:.3f} s wall, {rr['cpu_s']:.2f} s CPU ({rr['iterations']} it)"
        print(line, flush=True)
    med = lambda xs: statistics.median(xs)
    e2e, cpu, ins, comp = (med([c[k] for c in runs])
                           for k in ("end_to_end_s", "cpu_s", "solver_s", "compile_s"))
    print(f"median of {a.reps}: cvxpy end to end {e2e:.3f} s ({cpu:.2f} s CPU), inside Clarabel {ins:.3f} s, "
          f"compile {comp:.3f} s")
    if rust:
        rw, rc = med([r["wall_s"] for r in rust]), med([r["cpu_s"] for r in rust])
        print(f"median of {a.reps}: rust {rw:.3f} s wall ({rc:.2f} s CPU); cvxpy end to end / rust = "
              f"{e2e / rw:.2f}x wall, {cpu / rc:.2f}x CPU; inside Clarabel / rust = {ins / rw:.2f}x")
    worst = max(abs(c["objective"] - rust_obj) / abs(rust_obj) for c in runs)
    print(f"objective: rust {rust_obj:.10e}, cvxpy {runs[0]['objective']:.10e}, relative difference {worst:.2e}")
    if any(c["status"] != "optimal" for c in runs) or worst > a.rtol:
        sys.exit(f"cvxpy_relax: cvxpy does not reach the Rust optimum to {a.rtol:g}")


if __name__ == "__main__":
    main()
