//! The numbers `papers/` quotes as the output of a shipped command, rerun.
//!
//! Each test runs the command a document names (through the built binary,
//! as a reader would) and reads the quoted figure from the `.md` file itself,
//! found by a stable anchor: an HTML comment pair `<!-- NAME:begin -->` /
//! `<!-- NAME:end -->` around a table or a code block, a table row's label,
//! or a sentence's fixed words. The document's figure must equal the
//! command's to the digits the document prints, so a number edited in a
//! paper without a rerun fails here, and so does a code change that moves
//! a number without the paper being updated.
//!
//! Not asserted, on purpose:
//!
//! - wall-clock figures (the `plan s` and `seconds` columns, "in 20 s",
//!   speed tables, load averages): they depend on the machine and its load;
//! - results of searches stopped by `--time-limit` (the ieee33 `optimal`
//!   row of REPRODUCTION.md, the 600 s curves and case533mt_lo's 60 s and
//!   180 s results in certified.md and scaling.md, the `--time-limit 10` row
//!   of scaling.md): where the clock stops the search decides the incumbent
//!   and the bound, and so every gap computed against them;
//! - numbers from `examples/` and `benches/` that no `gridpoll` command
//!   prints (scaling.md's `relax_feeders` table, certified.md's
//!   `examples/certified.rs` runs at K = 10, 20, 48, 96, ac-truth.md's stress
//!   table driven by the bench's environment variables), and numbers a test
//!   prints rather than a command (ac-truth.md's Monte Carlo checks of the
//!   linearised experiment);
//! - ieee33-model.md's matrix figures (`X_18,18`, `λ_max(X)`, the spectrum
//!   of `A` and `Q`, `x0`, `P0`), which no command prints;
//! - REPRODUCTION.md's study table and optimum table, already regenerated
//!   against the document by `tests/reproduction.rs` and `tests/optimal.rs`;
//! - ranges and rounded summaries written as prose ("17–24 %", "a factor
//!   20", the 2-hour windows' "190–270"), and day.md's operating-point
//!   paragraph, whose runs need a scenario edited by hand (`v_ref` added).
//!
//! The default tier runs in seconds; `cargo test --release --test
//! papers_numbers -- --ignored` runs the checks that take longer (the AC
//! closed loop on case69 and case141 over 1 000 runs, case69's day, the
//! relaxed schedule of case69 and case141 at K = 96, the mixed-integer
//! program's roots on the paper).

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The text of `papers/NAME`.
fn paper(name: &str) -> String {
    std::fs::read_to_string(root().join("papers").join(name))
        .unwrap_or_else(|e| panic!("papers/{name}: {e}"))
}

/// The standard output of `gridpoll ARGS`, run from the repository root
/// (the documents' commands name scenarios relative to it).
fn gridpoll(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("gridpoll runs");
    assert!(
        out.status.success(),
        "gridpoll {}: {}\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 output")
}

fn gridpoll_json(args: &[&str]) -> Value {
    serde_json::from_str(&gridpoll(args)).expect("JSON output")
}

/// The text between `<!-- NAME:begin -->` and `<!-- NAME:end -->`.
fn between<'a>(doc: &'a str, name: &str) -> &'a str {
    let begin = format!("<!-- {name}:begin -->\n");
    let end = format!("<!-- {name}:end -->");
    let b = doc
        .find(&begin)
        .unwrap_or_else(|| panic!("no marker {begin:?}"))
        + begin.len();
    let e = doc[b..]
        .find(&end)
        .unwrap_or_else(|| panic!("no marker {end:?}"))
        + b;
    &doc[b..e]
}

/// The cells of every row of the Markdown table in `text`, trimmed; an
/// escaped `\|` inside a cell is a `|` of the cell, not a column.
fn rows(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .filter(|l| l.starts_with('|') && !l.starts_with("|---"))
        .map(|l| {
            let l = l.replace("\\|", "\u{1}");
            let inner = l.trim().trim_start_matches('|').trim_end_matches('|');
            inner
                .split('|')
                .map(|c| c.trim().replace('\u{1}', "|"))
                .collect()
        })
        .collect()
}

/// The row of `text`'s table whose first cell is `label`.
fn row(text: &str, label: &str) -> Vec<String> {
    rows(text)
        .into_iter()
        .find(|r| r[0] == label)
        .unwrap_or_else(|| panic!("no table row {label:?}"))
}

/// `doc` with every run of whitespace one space, so a sentence can be found
/// across the document's line breaks.
fn flat(doc: &str) -> String {
    doc.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Asserts that the document says `phrase`: fixed words with the command's
/// numbers written in. A number that drifted makes the phrase absent.
fn says(flat_doc: &str, phrase: &str) {
    assert!(
        flat_doc.contains(phrase),
        "the document does not say {phrase:?} (the number the command gives)"
    );
}

/// The number of decimals `token` prints (`"0.56"`: 2, `"24"`: 0).
fn decimals(token: &str) -> usize {
    token.split_once('.').map_or(0, |(_, d)| {
        d.chars().take_while(char::is_ascii_digit).count()
    })
}

/// `x` to the decimals of the document's `token`.
fn like(token: &str, x: f64) -> String {
    format!("{:.*}", decimals(token), x)
}

/// An integer with the documents' thin grouping (`174 806`).
fn grouped(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// The schedulers of `compare --format json`: the document itself without
/// a truth section, its `schedulers` with one.
fn schedulers(j: &Value) -> &Value {
    if j.is_array() {
        j
    } else {
        &j["schedulers"]
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn ci(v: &Value) -> (f64, f64) {
    (f(&v[0]), f(&v[1]))
}

/// The entry of `list` (JSON array of objects) whose `key` starts with
/// `name` (`sliding` finds `sliding-d3`).
fn entry<'a>(list: &'a Value, key: &str, name: &str) -> &'a Value {
    list.as_array()
        .expect("array")
        .iter()
        .find(|s| s[key].as_str().is_some_and(|n| n.starts_with(name)))
        .unwrap_or_else(|| panic!("no {key} {name:?}"))
}

/// A compare table printed by `gridpoll compare` as text, without its last
/// column (`plan s`, the planning time) and with runs of spaces made one,
/// line by line: what the document's copy of it must equal.
fn without_timing(text: &str) -> Vec<String> {
    let mut in_table = false;
    text.trim_matches('\n')
        .lines()
        .map(|l| {
            let mut words: Vec<&str> = l.split_whitespace().collect();
            if l.starts_with("---") {
                in_table = true;
                return String::from("---");
            }
            if l.trim().is_empty() {
                in_table = false;
            } else if in_table {
                words.pop();
            }
            words.join(" ")
        })
        .collect()
}

/// The fenced code block of `text` (between its ``` lines).
fn code_block(text: &str) -> &str {
    let b = text.find("```\n").expect("opening fence") + 4;
    let e = text[b..].find("```").expect("closing fence") + b;
    &text[b..e]
}

/// How many of two sequences' slots agree.
fn matches(a: &[u64], b: &[u64]) -> usize {
    a.iter().zip(b).filter(|(x, y)| x == y).count()
}

fn sequence(v: &Value) -> Vec<u64> {
    match v {
        Value::String(s) => s.split_whitespace().map(|x| x.parse().unwrap()).collect(),
        Value::Array(a) => a.iter().map(|x| x.as_u64().unwrap()).collect(),
        _ => panic!("not a sequence: {v}"),
    }
}

fn allocation(v: &Value) -> Vec<u64> {
    v.as_array()
        .expect("allocation")
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect()
}

// ---------------------------------------------------------------- REPRODUCTION.md

/// Oracle: the document's text versus the command's output. The block after
/// "The comparison table" in REPRODUCTION.md is what `gridpoll compare
/// scenarios/paper.toml` prints, every line and number but the planning
/// times. Fails when any Σ trace, mean J, CI, E[J], gain, allocation or
/// sequence the command prints moves, or when the document's copy is edited.
#[test]
fn reproduction_comparison_table_is_the_commands_output() {
    let doc = paper("REPRODUCTION.md");
    let quoted = code_block(between(&doc, "compare-paper"));
    let printed = gridpoll(&["compare", "scenarios/paper.toml"]);
    assert_eq!(without_timing(quoted), without_timing(&printed));
}

/// Oracle: the document's text versus the command's output. The relaxation
/// block of REPRODUCTION.md and the sentences around it (the certified
/// bound, `relaxed`'s cost and gain, its distance to the optimum, argmax's
/// and sigma-delta's Σ trace) against `gridpoll compare scenarios/paper.toml
/// --schedulers round-robin,greedy,sliding-d5,relaxed,relaxed-argmax,relaxed-sigma-delta`,
/// with the optimum from `gridpoll compare scenarios/paper.toml` (its
/// `optimal` row).
#[test]
fn reproduction_relaxation_block_and_sentences() {
    let doc = paper("REPRODUCTION.md");
    let args = [
        "compare",
        "scenarios/paper.toml",
        "--schedulers",
        "round-robin,greedy,sliding-d5,relaxed,relaxed-argmax,relaxed-sigma-delta",
    ];
    let printed = gridpoll(&args);
    let quoted = code_block(between(&doc, "compare-relaxed"));
    assert_eq!(without_timing(quoted), without_timing(&printed));

    let mut json_args = args.to_vec();
    json_args.extend(["--format", "json", "--no-timing"]);
    let j = gridpoll_json(&json_args);
    let s = schedulers(&j);
    let relaxed = entry(s, "scheduler", "relaxed");
    let lb = f(&relaxed["lower_bound"]);
    let default = gridpoll_json(&[
        "compare",
        "scenarios/paper.toml",
        "--format",
        "json",
        "--no-timing",
    ]);
    let optimum = f(&entry(schedulers(&default), "scheduler", "optimal")["trace_cost"]);
    let rc = f(&relaxed["trace_cost"]);
    let flat = flat(&doc);
    says(
        &flat,
        &format!("no schedule has Σ trace(P_k) below {lb:.4}**"),
    );
    says(
        &flat,
        &format!(
            "schedule reaches {rc:.4} (better than sliding d = 5's {:.4}, {:.2} % above the optimum {optimum:.4}), and its E[J] gain over round-robin is {:.2} % (exact)",
            f(&entry(s, "scheduler", "sliding-d5")["trace_cost"]),
            100.0 * (rc - optimum) / optimum,
            f(&relaxed["exact_gain_vs_baseline_pct"]),
        ),
    );
    says(
        &flat,
        &format!(
            "fails badly (Σ trace {:.1}:",
            f(&entry(s, "scheduler", "relaxed-argmax")["trace_cost"])
        ),
    );
    says(
        &flat,
        &format!(
            "sigma-delta rounding gives {:.2};",
            f(&entry(s, "scheduler", "relaxed-sigma-delta")["trace_cost"])
        ),
    );
}

/// Oracle: the document's text versus the command's output. The gridpoll
/// column of REPRODUCTION.md's "Paper vs gridpoll" table (matches with the
/// published sequence, which the table's paper column gives; allocations;
/// gains with their CIs; Σ trace) and the lqg paragraph, against `gridpoll
/// compare scenarios/paper.toml` and `… --objective lqg --schedulers
/// round-robin,sliding-d5` in JSON (the first with the three schedules the
/// table names). The schedule-dependent part of J of the
/// trace schedule is the lqg schedule's `lqg objective` plus the two E[J]'s
/// difference, since the lqg objective is E[J] less a schedule-independent
/// constant (the paragraph's own statement, tested in `tests/expected.rs`).
#[test]
fn reproduction_paper_vs_gridpoll_table_and_lqg_paragraph() {
    let doc = paper("REPRODUCTION.md");
    // The three schedules the table quotes; common random numbers give each
    // the same figures as in the scenario's full comparison.
    let j = gridpoll_json(&[
        "compare",
        "scenarios/paper.toml",
        "--schedulers",
        "round-robin,greedy,sliding-d5",
        "--format",
        "json",
        "--no-timing",
    ]);
    let s = schedulers(&j);
    let (rr, greedy, sliding) = (
        entry(s, "scheduler", "round-robin"),
        entry(s, "scheduler", "greedy"),
        entry(s, "scheduler", "sliding-d5"),
    );
    let table = &doc[doc.find("## Paper vs gridpoll").expect("section")..];
    let published: Vec<u64> = row(table, "published sensor sequence (40 slots)")[1]
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(published.len(), 40);
    assert_eq!(
        row(table, "published sensor sequence (40 slots)")[2],
        format!(
            "identical, {}/40 slots — but from the **greedy** search (d = 1); sliding d = 5 matches {}/40",
            matches(&sequence(&greedy["sequence"]), &published),
            matches(&sequence(&sliding["sequence"]), &published)
        )
    );
    let (ga, sa, ra) = (
        allocation(&greedy["allocation"]),
        allocation(&sliding["allocation"]),
        allocation(&rr["allocation"]),
    );
    assert_eq!(
        row(table, "Table I allocation S1/S2/S3")[2],
        format!(
            "greedy: {} / {} / {}; sliding d = 5: {} / {} / {}",
            ga[0], ga[1], ga[2], sa[0], sa[1], sa[2]
        )
    );
    let gain = |x: &Value| {
        let (lo, hi) = ci(&x["gain_ci95"]);
        format!("{:.2} % [{lo:.2}, {hi:.2}]", f(&x["gain_vs_baseline_pct"]))
    };
    assert_eq!(
        row(table, "cost reduction vs round-robin (Fig. 4)")[2],
        format!(
            "sliding d = 5: {} (2000 runs, seed 2012), exact {:.2} %; greedy {}, exact {:.2} %",
            gain(sliding),
            f(&sliding["exact_gain_vs_baseline_pct"]),
            gain(greedy),
            f(&greedy["exact_gain_vs_baseline_pct"])
        )
    );
    assert_eq!(
        row(
            table,
            "voltage 3 converges faster with the strategy (Fig. 3)"
        )[2],
        format!(
            "yes: S3 gets {}–{} slots instead of {} (see `figures/`)",
            ga[2], sa[2], ra[2]
        )
    );
    assert_eq!(
        row(table, "smaller estimation error (Fig. 5)")[2],
        format!(
            "Σ trace(P_k): {:.2} (d = 5), {:.2} (greedy) vs {:.2} (round-robin)",
            f(&sliding["trace_cost"]),
            f(&greedy["trace_cost"]),
            f(&rr["trace_cost"])
        )
    );

    let lqg = gridpoll_json(&[
        "compare",
        "scenarios/paper.toml",
        "--objective",
        "lqg",
        "--schedulers",
        "round-robin,sliding-d5",
        "--format",
        "json",
        "--no-timing",
    ]);
    let ls = entry(schedulers(&lqg), "scheduler", "sliding-d5");
    let (e_lqg, e_trace) = (f(&ls["expected_cost"]), f(&sliding["expected_cost"]));
    let part_lqg = f(&ls["objective_cost"]);
    let part_trace = part_lqg + e_trace - e_lqg;
    says(
        &flat(&doc),
        &format!(
            "sliding d = 5 with `--objective lqg` gives E[J] = {e_lqg:.2} against {e_trace:.2} for the trace objective: **{:.2} %** below round-robin instead of {:.2} %, and {:.1} % less of the schedule-dependent part of J ({part_trace:.2} → {part_lqg:.2}), at a larger Σ trace(P_k) ({:.2} vs {:.2})",
            f(&ls["exact_gain_vs_baseline_pct"]),
            f(&sliding["exact_gain_vs_baseline_pct"]),
            100.0 * (1.0 - part_lqg / part_trace),
            f(&ls["trace_cost"]),
            f(&sliding["trace_cost"]),
        ),
    );
}

/// Oracle: the document's text versus the command's output. REPRODUCTION.md's
/// scaling-study table on the paper against `gridpoll study
/// scenarios/paper.toml` (every cell but `seconds`), the sentence on d = 5's
/// and greedy's gaps, and the branch and bound's node counts against
/// `gridpoll schedule scenarios/paper.toml --scheduler optimal --json`.
#[test]
fn reproduction_paper_study_and_node_counts() {
    let doc = paper("REPRODUCTION.md");
    let quoted = between(&doc, "study-paper");
    let printed = gridpoll(&["study", "scenarios/paper.toml"]);
    assert_eq!(
        quoted.lines().next(),
        printed.lines().next(),
        "the study's title line"
    );
    let drop_seconds = |mut r: Vec<String>| {
        r.remove(3);
        r
    };
    let q: Vec<_> = rows(quoted).into_iter().map(drop_seconds).collect();
    let p: Vec<_> = rows(&printed).into_iter().map(drop_seconds).collect();
    assert_eq!(q, p);

    let gap = |name: &str| {
        p.iter().find(|r| r[0] == name).expect("study row")[2]
            .trim_end_matches(" %")
            .parse::<f64>()
            .unwrap()
    };
    let flat = flat(&doc);
    says(
        &flat,
        &format!(
            "The paper's d = 5 is within {:.2} % of the optimum on Σ trace(P_k); the published (greedy) sequence is {:.2} % above it.",
            gap("sliding-d5"),
            gap("greedy")
        ),
    );
    let opt = gridpoll_json(&[
        "schedule",
        "scenarios/paper.toml",
        "--scheduler",
        "optimal",
        "--json",
        "--no-timing",
    ]);
    let n = |k: &str| grouped(opt[k].as_u64().unwrap());
    says(
        &flat,
        &format!(
            "(`--scheduler optimal`: {} nodes expanded, {} pruned by dominance, {} by bounds;",
            n("nodes_expanded"),
            n("nodes_pruned_dominance"),
            n("nodes_pruned_bound")
        ),
    );
}

/// Oracle: the document's text versus the command's output. The cost column
/// of REPRODUCTION.md's ieee33 study for the heuristics, against `gridpoll
/// study scenarios/ieee33.toml` with those schedulers. The document's command
/// adds `optimal --time-limit 120`; its row, the reference bound and so
/// every gap depend on where the clock stopped the search and are not
/// asserted, while the heuristics' costs do not depend on it.
#[test]
fn reproduction_ieee33_study_heuristic_costs() {
    let doc = paper("REPRODUCTION.md");
    let quoted = rows(between(&doc, "study-ieee33"));
    let printed = rows(&gridpoll(&[
        "study",
        "scenarios/ieee33.toml",
        "--schedulers",
        "round-robin,greedy,sliding-d1,sliding-d2,sliding-d3",
    ]));
    let mut checked = 0;
    for p in printed.iter().skip(1) {
        let q = quoted
            .iter()
            .find(|q| q[0] == p[0])
            .unwrap_or_else(|| panic!("no row {:?} in the document", p[0]));
        assert_eq!(q[1], p[1], "cost of {}", p[0]);
        checked += 1;
    }
    assert_eq!(checked, 5);
}

/// `gridpoll schedule SCENARIO --scheduler SCHEDULER --json --no-timing EXTRA…`.
fn schedule(scenario: &str, scheduler: &str, extra: &[&str]) -> Value {
    let mut a = vec![
        "schedule",
        scenario,
        "--scheduler",
        scheduler,
        "--json",
        "--no-timing",
    ];
    a.extend(extra);
    gridpoll_json(&a)
}

// ---------------------------------------------------------------- certified.md

/// Oracle: the document's text versus the command's output. certified.md's
/// figures that a shipped command prints without a clock: `relaxed` alone on
/// ieee33 K = 40 (`schedule --scheduler relaxed --json`), the branch and
/// bound's root certificate and first incumbent there (`--scheduler optimal
/// --max-nodes 1`: both come before any node is expanded), sliding d = 10 on
/// the paper, and the paper's node counts (`--scheduler optimal`).
#[test]
fn certified_figures_without_a_clock() {
    let doc = paper("certified.md");
    let flat = flat(&doc);
    let relaxed = schedule("scenarios/ieee33.toml", "relaxed", &[]);
    says(
        &flat,
        &format!(
            "on ieee33 K = 40 `relaxed` alone gives {:.4} with a certified bound of {:.4} (gap {:.2} %",
            f(&relaxed["trace_cost"]),
            f(&relaxed["lower_bound"]),
            f(&relaxed["gap_pct"])
        ),
    );
    let root = schedule("scenarios/ieee33.toml", "optimal", &["--max-nodes", "1"]);
    says(
        &flat,
        &format!(
            "(bound {:.6} at 9.6 s, the root relaxation",
            f(&root["root_bound"])
        ),
    );
    says(
        &flat,
        &format!("the incumbent is {:.6} throughout", f(&root["trace_cost"])),
    );
    let d10 = schedule("scenarios/paper.toml", "sliding-d10", &[]);
    says(&flat, &format!("cost {:.6}.", f(&d10["trace_cost"])));

    let opt = schedule("scenarios/paper.toml", "optimal", &[]);
    // The measurement tables name nodes the search expanded and dropped;
    // those counters are the schedule command's (the same search).
    let expanded = grouped(opt["nodes_expanded"].as_u64().unwrap());
    let dominance = grouped(opt["nodes_pruned_dominance"].as_u64().unwrap());
    let vitus = rows(between(&doc, "vitus"))
        .into_iter()
        .find(|r| r[0] == "paper K = 40" && r[1] == "pairwise")
        .expect("the pairwise row of the paper at K = 40");
    assert_eq!((&vitus[3], &vitus[4]), (&expanded, &dominance));
    let shared: Vec<_> = rows(between(&doc, "shared-prediction"))
        .into_iter()
        .filter(|r| r[0] == "paper K = 40")
        .collect();
    assert_eq!(shared.len(), 2, "the shared-prediction table's paper rows");
    for r in shared {
        assert_eq!(r[3], expanded, "nodes of the shared-prediction table");
    }
}

/// Oracle: the document's text versus the command's output. certified.md's
/// roots of the mixed-integer formulation on the paper at K = 40 (`schedule
/// --scheduler miqp|miqp-perspective --max-nodes 1 --json`: coefficients,
/// quadratic nonzeros, big-M and perspective root bounds) against its table
/// and its sentence comparing the perspective root with `relaxed`'s bound;
/// the times and memory in those cells are not asserted.
#[test]
#[ignore = "long: two interior-point solves of the paper's mixed-integer program (about 5 s)"]
fn certified_mixed_integer_roots() {
    let doc = paper("certified.md");
    let flat = flat(&doc);
    let paper_relaxed = schedule("scenarios/paper.toml", "relaxed", &[]);
    let persp = schedule(
        "scenarios/paper.toml",
        "miqp-perspective",
        &["--max-nodes", "1"],
    );
    let big_m = schedule("scenarios/paper.toml", "miqp", &["--max-nodes", "1"]);
    says(
        &flat,
        &format!(
            "paper K = 40: {:.6} against {:.6}",
            f(&persp["root_bound"]),
            f(&paper_relaxed["lower_bound"])
        ),
    );
    let opt = schedule("scenarios/paper.toml", "optimal", &[]);
    let r = row(between(&doc, "miqp-roots"), "paper K = 40");
    assert_eq!(r[1], grouped(persp["coefficients"].as_u64().unwrap()));
    assert_eq!(r[2], grouped(persp["hessian_nnz"].as_u64().unwrap()));
    let lead = |cell: &str| cell.split_whitespace().next().unwrap().to_string();
    assert_eq!(lead(&r[3]), like(&lead(&r[3]), f(&big_m["root_bound"])));
    assert_eq!(lead(&r[4]), like(&lead(&r[4]), f(&persp["root_bound"])));
    assert_eq!(r[5], format!("{:.6}", f(&opt["trace_cost"])));
}

// ---------------------------------------------------------------- scaling.md

/// The cost, certified LB and gap cells of scaling.md's standalone
/// `schedule --scheduler relaxed --json` row `label`, against that command
/// on `scenario`.
fn scaling_standalone_row(label: &str, scenario: &str) -> Value {
    let doc = paper("scaling.md");
    let r = row(between(&doc, "relaxed-standalone"), label);
    let j = gridpoll_json(&[
        "schedule",
        scenario,
        "--scheduler",
        "relaxed",
        "--json",
        "--no-timing",
    ]);
    assert_eq!(r[3], format!("{:.6}", f(&j["trace_cost"])), "{label}: cost");
    assert_eq!(r[4], format!("{:.6}", f(&j["lower_bound"])), "{label}: LB");
    assert_eq!(r[5], format!("{:.2} %", f(&j["gap_pct"])), "{label}: gap");
    j
}

/// Oracle: the document's text versus the command's output. scaling.md's
/// standalone rows for ieee33 and the paper at K = 40 (cost, certified
/// bound, gap) against `gridpoll schedule SCENARIO --scheduler relaxed
/// --json`, which without a time limit is deterministic (the document says
/// so); the times in the row are not asserted.
#[test]
fn scaling_relaxed_standalone_small_cases() {
    scaling_standalone_row("ieee33 K = 40 (7 pairs)", "scenarios/ieee33.toml");
    scaling_standalone_row("paper K = 40 (7 pairs)", "scenarios/paper.toml");
}

/// Oracle: the document's text versus the command's output. scaling.md's
/// standalone rows for case69 and case141 at K = 96, and the certificates
/// table's case141 row (round-robin's and greedy's Σ trace from `schedule
/// --scheduler round-robin|greedy --json`, the best found and the bound from
/// `--scheduler relaxed`, and the percentages derived from them as the
/// column heads say).
#[test]
#[ignore = "long: the relaxed schedule of case69 and case141 at K = 96 (about 15 s)"]
fn scaling_relaxed_standalone_large_cases() {
    scaling_standalone_row("case69 K = 96 (3 pairs)", "scenarios/case69.toml");
    let relaxed = scaling_standalone_row("case141 K = 96 (3 pairs)", "scenarios/case141.toml");
    let doc = paper("scaling.md");
    let r = row(between(&doc, "certificates"), "case141");
    let cost = |s: &str| {
        f(&gridpoll_json(&[
            "schedule",
            "scenarios/case141.toml",
            "--scheduler",
            s,
            "--json",
            "--no-timing",
        ])["trace_cost"])
    };
    let (rr, greedy) = (cost("round-robin"), cost("greedy"));
    let (best, lb) = (f(&relaxed["trace_cost"]), f(&relaxed["lower_bound"]));
    assert_eq!(r[1], format!("{rr:.3}"));
    assert_eq!(r[2], format!("{greedy:.3}"));
    assert_eq!(r[3], format!("{best:.3} (relaxed)"));
    assert_eq!(r[4], format!("{lb:.3}"));
    assert_eq!(r[5], format!("≤ {:.2} %", 100.0 * (greedy - lb) / lb));
    assert_eq!(
        r[6],
        format!(
            "≥ {:.1} %, ≤ {:.1} %",
            100.0 * (rr - best) / best,
            100.0 * (rr - lb) / lb
        )
    );
}

// ---------------------------------------------------------------- feeder-model.md, ieee33-model.md

/// Oracle: the document's text versus the command's output. feeder-model.md's
/// table of checks against independent sources (buses, branches in service
/// and open, total load, LinDistFlow and AC minimum voltage, published
/// figure) against `gridpoll feeder --matpower CASE --json` for the four
/// shipped cases.
#[test]
fn feeder_model_checks_table() {
    let doc = paper("feeder-model.md");
    let table = between(&doc, "feeder-checks");
    for case in ["case33bw", "case69", "case141", "case533mt_lo"] {
        let j = gridpoll_json(&[
            "feeder",
            "--matpower",
            &format!("scenarios/data/matpower/{case}.m"),
            "--json",
        ]);
        let r = row(table, case);
        assert_eq!(r[1], j["buses"].to_string(), "{case}: buses");
        assert_eq!(
            r[2],
            format!("{} / {}", j["branches_in_service"], j["open_switches"]),
            "{case}: branches"
        );
        let (p, q) = (f(&j["total_load_mw"]), f(&j["total_load_mvar"]));
        let signed = |x: f64| {
            if x < 0.0 {
                format!("−{:.3}", -x)
            } else {
                format!("{x:.3}")
            }
        };
        let load = format!(
            "{} MW {} {:.3} MVAr",
            signed(p),
            if q < 0.0 { "−" } else { "+" },
            q.abs()
        );
        assert!(r[3].starts_with(&load), "{case}: total load {load}");
        let voltage = |cell: &str, v: &Value| {
            let token = cell.split_whitespace().next().unwrap();
            format!("{} at {}", like(token, f(&v["pu"])), v["bus"])
        };
        let lin = &j["lindistflow_min_voltage"];
        assert_eq!(r[4], voltage(&r[4], lin), "{case}: LinDistFlow min |V|");
        let ac = voltage(&r[5], &j["ac_min_voltage"]);
        assert!(r[5].starts_with(&ac), "{case}: AC min |V| {ac}");
        if let Some(rest) = r[5].strip_prefix(&ac) {
            if let Some(max) = rest.trim().strip_prefix("(max ") {
                let max = max.trim_end_matches(')');
                assert_eq!(max, like(max, f(&j["ac_max_voltage_pu"])), "{case}: max");
            }
        }
        match &j["published_min_voltage"] {
            Value::Null => assert_eq!(r[6], "—", "{case}: published"),
            v => assert_eq!(r[6], voltage(&r[6], v), "{case}: published"),
        }
    }
}

/// Oracle: the document's text versus the command's output. ieee33-model.md's
/// base-case minimum voltages (LinDistFlow and AC), total load, branch and
/// tie-switch counts and spectral radius, against `gridpoll feeder --json`
/// (the CSV path that writes scenarios/ieee33.toml). The first-order
/// magnitude row has no command that prints it and is not asserted.
#[test]
fn ieee33_model_base_case() {
    let doc = paper("ieee33-model.md");
    let j = gridpoll_json(&["feeder", "--json"]);
    let table = between(&doc, "base-case");
    // The first cell holds `|V|` in a code span, whose pipes `rows` would
    // split: the row is found by its opening words, the figures are its
    // last two cells.
    for (label, key) in [
        ("| LinDistFlow, ", "lindistflow_min_voltage"),
        ("| full AC power flow ", "ac_min_voltage"),
    ] {
        let line = table
            .lines()
            .find(|l| l.starts_with(label))
            .unwrap_or_else(|| panic!("no row {label:?}"));
        let r = &rows(line)[0];
        let n = r.len();
        assert_eq!(r[n - 2], format!("{:.4} p.u.", f(&j[key]["pu"])), "{label}");
        assert_eq!(r[n - 1], j[key]["bus"].to_string(), "{label}");
    }
    let flat = flat(&doc);
    says(
        &flat,
        &format!(
            "Total load {:.0} kW + {:.0} kvar",
            1e3 * f(&j["total_load_mw"]),
            1e3 * f(&j["total_load_mvar"])
        ),
    );
    says(
        &flat,
        &format!(
            "{} buses, {} in-service branches",
            j["buses"], j["branches_in_service"]
        ),
    );
    says(&flat, &format!("the {} tie switches", j["open_switches"]));
    says(
        &flat,
        &format!(
            "**spectral radius is a + c = {:.2}**",
            f(&j["spectral_radius"])
        ),
    );
}

// ---------------------------------------------------------------- ac-truth.md

/// Checks ac-truth.md's ranking-table rows of `feeder` against `gridpoll
/// compare scenarios/FEEDER_ac.toml --runs 1000 --schedulers SCHEDULERS`
/// (what `cargo bench --bench ac` runs: the scenario's seed, default limits).
fn ac_ranking_rows(feeder: &str, schedulers: &str) -> Value {
    let doc = paper("ac-truth.md");
    let scenario = format!("scenarios/{feeder}_ac.toml");
    let j = gridpoll_json(&[
        "compare",
        &scenario,
        "--runs",
        "1000",
        "--schedulers",
        schedulers,
        "--format",
        "json",
        "--no-timing",
    ]);
    let t = &j["truth"];
    // Rows after the first of a feeder leave the feeder cell empty.
    let mut current = String::new();
    let mut checked = 0;
    for r in rows(between(&doc, "ac-ranking")).into_iter().skip(1) {
        if !r[0].is_empty() {
            current = r[0].clone();
        }
        if current != feeder {
            continue;
        }
        let s = entry(&t["schedulers"], "scheduler", &r[1]);
        let pm = |mean: &str, ci_key: &str| {
            let (lo, hi) = ci(&s[ci_key]);
            format!("{:.2} ± {:.2}", f(&s[mean]), (hi - lo) / 2.0)
        };
        let what = format!("{feeder} {}", r[1]);
        assert_eq!(
            r[2],
            format!("{:.2}", f(&s["expected_cost"])),
            "{what}: E[J]"
        );
        assert_eq!(
            r[3],
            pm("linear_mean_cost", "linear_ci95"),
            "{what}: J linear"
        );
        assert_eq!(r[4], pm("truth_mean_cost", "truth_ci95"), "{what}: J ac");
        if s["baseline"].as_bool() == Some(true) {
            assert_eq!((r[5].as_str(), r[6].as_str()), ("—", "—"), "{what}");
            let holds = t["ranking_holds"].as_bool().unwrap();
            assert_eq!(r[8].starts_with("holds"), holds, "{what}: ranking");
            let same = t["same_order"].as_bool().unwrap();
            assert_eq!(r[8].contains("same order"), same, "{what}: same order");
        } else {
            let gain = |k: &str| format!("{:+.2} %", f(&s[k]));
            assert_eq!(
                r[5],
                gain("linear_gain_vs_baseline_pct"),
                "{what}: gain linear"
            );
            assert_eq!(r[6], gain("truth_gain_vs_baseline_pct"), "{what}: gain ac");
        }
        let token = r[7].trim_end_matches(" %");
        assert_eq!(
            token,
            like(token, 100.0 * f(&s["truth_saturated_fraction"])),
            "{what}: saturated"
        );
        checked += 1;
    }
    assert_eq!(checked, schedulers.split(',').count(), "{feeder}: rows");
    j
}

/// Oracle: the document's text versus the command's output. ac-truth.md's
/// ranking table for case33bw (E[J], J linear and J ac with their CI
/// half-widths, gains, saturation, the verdict) and the exact E[J] its
/// linearised-experiment paragraph compares against, from `gridpoll compare
/// scenarios/case33bw_ac.toml --runs 1000`.
#[test]
fn ac_truth_case33bw_rows() {
    let j = ac_ranking_rows("case33bw", "round-robin,greedy,sliding");
    let s = &j["truth"]["schedulers"];
    let flat = flat(&paper("ac-truth.md"));
    says(
        &flat,
        &format!(
            "against {:.2} (round-robin)",
            f(&entry(s, "scheduler", "round-robin")["expected_cost"])
        ),
    );
    says(
        &flat,
        &format!(
            "against {:.2} (greedy)",
            f(&entry(s, "scheduler", "greedy")["expected_cost"])
        ),
    );
}

/// Oracle: the document's text versus the command's output. ac-truth.md's
/// ranking table for case69 and case141, as for case33bw.
#[test]
#[ignore = "long: 1 000 AC closed-loop runs of case69 and case141 over 96 slots (about 20 s)"]
fn ac_truth_case69_and_case141_rows() {
    ac_ranking_rows("case69", "round-robin,greedy,sliding");
    ac_ranking_rows("case141", "round-robin,greedy");
}

// ---------------------------------------------------------------- day.md

/// One schedule's figures in a day comparison, from `compare --format json`
/// (`truth.schedulers[]`) or from a sweep point's row.
struct DayRow {
    linear: f64,
    ac: f64,
    linear_gain: (f64, f64, f64),
    ac_gain: (f64, f64, f64),
    linear_share: Option<(f64, f64, f64)>,
    ac_share: Option<(f64, f64, f64)>,
    ac_outside: f64,
    ac_saturated: f64,
    ac_v_min: f64,
    expected: f64,
}

fn with_ci(v: &Value, ci_v: &Value) -> Option<(f64, f64, f64)> {
    v.as_f64().map(|x| {
        let (lo, hi) = ci(ci_v);
        (x, lo, hi)
    })
}

impl DayRow {
    fn from_compare(s: &Value) -> Self {
        DayRow {
            linear: f(&s["linear_mean_cost"]),
            ac: f(&s["truth_mean_cost"]),
            linear_gain: with_ci(&s["linear_gain_vs_baseline_pct"], &s["linear_gain_ci95"])
                .unwrap(),
            ac_gain: with_ci(&s["truth_gain_vs_baseline_pct"], &s["truth_gain_ci95"]).unwrap(),
            linear_share: with_ci(
                &s["linear_share_of_reachable_gain_pct"],
                &s["linear_share_ci95"],
            ),
            ac_share: with_ci(
                &s["truth_share_of_reachable_gain_pct"],
                &s["truth_share_ci95"],
            ),
            ac_outside: f(&s["day"]["truth"]["outside_range_a_fraction"]),
            ac_saturated: f(&s["truth_saturated_fraction"]),
            ac_v_min: f(&s["day"]["truth"]["v_min_pu"]),
            expected: f(&s["expected_cost"]),
        }
    }

    fn from_sweep(r: &Value) -> Self {
        let ac = &r["ac"];
        DayRow {
            linear: f(&r["mean_cost"]),
            ac: f(&ac["mean_cost"]),
            linear_gain: with_ci(&r["gain_vs_baseline_pct"], &r["gain_ci95"]).unwrap(),
            ac_gain: with_ci(&ac["gain_vs_baseline_pct"], &ac["gain_ci95"]).unwrap(),
            linear_share: with_ci(&r["share_of_reachable_gain_pct"], &r["share_ci95"]),
            ac_share: with_ci(&ac["share_of_reachable_gain_pct"], &ac["share_ci95"]),
            ac_outside: f(&ac["day"]["outside_range_a_fraction"]),
            ac_saturated: f(&ac["saturated_fraction"]),
            ac_v_min: f(&ac["day"]["v_min_pu"]),
            expected: f(&r["expected_cost"]),
        }
    }
}

/// The schedules of one window (or the whole day), by name.
type Window = Vec<(String, DayRow)>;

fn get<'a>(w: &'a Window, name: &str) -> &'a DayRow {
    &w.iter()
        .find(|(n, _)| n.starts_with(name))
        .unwrap_or_else(|| panic!("no schedule {name}"))
        .1
}

/// The day study's windows of `feeder`, in the tables' order (night, noon,
/// cloud ramp, evening from one sweep over `profile_start`; the whole day
/// from one compare), by the commands day.md quotes.
fn day_windows(feeder: &str) -> Vec<Window> {
    let scenario = format!("scenarios/{feeder}_day.toml");
    let schedulers = "uncontrolled,round-robin,greedy,sliding,relaxed,all-meters";
    let dir = std::env::temp_dir().join(format!(
        "gridpoll-papers-numbers-{}-{feeder}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("w.json");
    let out_s = out.to_str().unwrap();
    gridpoll(&[
        "sweep",
        &scenario,
        "--set",
        "horizon=16",
        "--set",
        "feeder.profile_start=0,40,54,72",
        "--schedulers",
        schedulers,
        "--runs",
        "200",
        "--json",
        out_s,
    ]);
    let sweep: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let mut windows: Vec<Window> = sweep["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            p["rows"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| {
                    (
                        r["scheduler"].as_str().unwrap().to_string(),
                        DayRow::from_sweep(r),
                    )
                })
                .collect()
        })
        .collect();
    let day = gridpoll_json(&[
        "compare",
        &scenario,
        "--schedulers",
        schedulers,
        "--no-timing",
        "--format",
        "json",
    ]);
    windows.push(
        day["truth"]["schedulers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                (
                    s["scheduler"].as_str().unwrap().to_string(),
                    DayRow::from_compare(s),
                )
            })
            .collect(),
    );
    windows
}

const WINDOWS: [&str; 5] = [
    "night 00–04",
    "noon 10–14",
    "cloud ramp 13:30–17:30",
    "evening 18–22",
    "whole day",
];

/// Checks both of day.md's tables for `feeder` (`sliding` is the column's
/// head, `sliding-d3` or `sliding-d2`) against [`day_windows`].
fn day_tables(feeder: &str, sliding: &str) -> Vec<Window> {
    let doc = paper("day.md");
    let windows = day_windows(feeder);
    let gain = |g: (f64, f64, f64)| format!("{:+.2} [{:+.2}, {:+.2}]", g.0, g.1, g.2);
    let share = |s: Option<(f64, f64, f64)>| {
        let s = s.expect("a share");
        format!("{:+.0} % [{:+.0}, {:+.0}]", s.0, s.1, s.2)
    };
    let costs = between(&doc, &format!("day-{feeder}"));
    let shares = between(&doc, &format!("day-{feeder}-shares"));
    assert_eq!(rows(costs)[0][3], sliding);
    assert_eq!(rows(shares)[0][2], sliding);
    for (label, w) in WINDOWS.iter().zip(&windows) {
        let what = format!("{feeder}, {label}");
        let (rr, g, s, r, all) = (
            get(w, "round-robin"),
            get(w, "greedy"),
            get(w, "sliding"),
            get(w, "relaxed"),
            get(w, "all-meters"),
        );
        let row_c = row(costs, label);
        let expected = vec![
            label.to_string(),
            format!("{:.1} | {:.1}", rr.linear, rr.ac),
            format!("{} | {}", gain(g.linear_gain), gain(g.ac_gain)),
            format!("{:+.2} | {:+.2}", s.linear_gain.0, s.ac_gain.0),
            format!("{:+.2} | {:+.2}", r.linear_gain.0, r.ac_gain.0),
            format!("{} | {}", gain(all.linear_gain), gain(all.ac_gain)),
            format!(
                "{:.2} % → {:.2} %",
                100.0 * get(w, "uncontrolled").ac_outside,
                100.0 * rr.ac_outside
            ),
            format!("{:.0} %", 100.0 * rr.ac_saturated),
        ];
        assert_eq!(row_c, expected, "{what}: costs and gains");
        let row_s = row(shares, label);
        let expected = vec![
            label.to_string(),
            format!("{} | {}", share(g.linear_share), share(g.ac_share)),
            format!("{} | {}", share(s.linear_share), share(s.ac_share)),
            format!("{} | {}", share(r.linear_share), share(r.ac_share)),
        ];
        assert_eq!(row_s, expected, "{what}: shares of the reachable gain");
    }
    windows
}

/// Oracle: the document's text versus the command's output. day.md's two
/// case33bw tables (round-robin's J, the gains with their CIs, the shares
/// of the reachable gain, Range A, saturation; four 4-hour windows and the
/// whole day) against the sweep and the compare it quotes, and the figures
/// of "What it says" those commands give for case33bw.
#[test]
fn day_case33bw_tables() {
    let w = day_tables("case33bw", "sliding-d3");
    let day = &w[4];
    let flat = flat(&paper("day.md"));
    let (un, rr) = (get(day, "uncontrolled"), get(day, "round-robin"));
    says(
        &flat,
        &format!(
            "over the day falls from {:.2} % to {:.2} % on case33bw",
            100.0 * un.ac_outside,
            100.0 * rr.ac_outside
        ),
    );
    says(
        &flat,
        &format!(
            "the lowest voltage rises from {:.3} to {:.3} p.u. (case33bw)",
            un.ac_v_min, rr.ac_v_min
        ),
    );
    let evening = &w[3];
    says(
        &flat,
        &format!(
            "In the evening window case33bw goes from {:.2} % to {:.2} %.",
            100.0 * get(evening, "uncontrolled").ac_outside,
            100.0 * get(evening, "round-robin").ac_outside
        ),
    );
    says(
        &flat,
        &format!(
            "is {:.1} times the exact, unlimited E[J] on case33bw",
            rr.linear / rr.expected
        ),
    );
}

/// Oracle: the document's text versus the command's output. day.md's two
/// case69 tables, as for case33bw, and the case69 figures of "What it
/// says" (Range A and the lowest voltage over the day, J against E[J], the
/// evening window's E[J] of all-meters against round-robin).
#[test]
#[ignore = "long: 200 AC runs of case69 over a day and four windows, six schedules each (about 10 s)"]
fn day_case69_tables() {
    let w = day_tables("case69", "sliding-d2");
    let day = &w[4];
    let flat = flat(&paper("day.md"));
    let (un, rr) = (get(day, "uncontrolled"), get(day, "round-robin"));
    says(
        &flat,
        &format!(
            "and from {:.2} % to {:.2} % on case69",
            100.0 * un.ac_outside,
            100.0 * rr.ac_outside
        ),
    );
    says(
        &flat,
        &format!("and from {:.3} to {:.3} (case69)", un.ac_v_min, rr.ac_v_min),
    );
    says(
        &flat,
        &format!("and {:.1} times on case69", rr.linear / rr.expected),
    );
    let evening = &w[3];
    says(
        &flat,
        &format!(
            "(the exact E[J] column: {} against {})",
            grouped(get(evening, "all-meters").expected.round() as u64),
            grouped(get(evening, "round-robin").expected.round() as u64)
        ),
    );
}
