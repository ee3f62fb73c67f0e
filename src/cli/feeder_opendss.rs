//! `gridpoll feeder --opendss FILE.dss`: read a three-phase feeder from an
//! OpenDSS script, solve its power flow at the nominal loads, print the
//! summary and every node's voltage (or `--json`), and with `--out` write a
//! scenario whose `[feeder]` names the script; with `--positive-sequence`
//! write its balanced single-phase equivalent as a MATPOWER case
//! (`crate::feeder::phased::positive_sequence`).

use super::common::{emit, json_text, Failure};
use super::feeder::{case_path_from, FeederArgs};
use crate::output::report::three_phase;
use std::path::Path;

/// `gridpoll feeder --opendss`.
pub(super) fn command(a: &FeederArgs, script: &Path) -> Result<(), Failure> {
    // The model options are the MATPOWER path's: a three-phase feeder has
    // no closed-loop model to apply them to yet.
    let model_flags = [
        (a.expanded, "--expanded"),
        (a.truth.is_some(), "--truth"),
        (a.q_max_mvar.is_some(), "--q-max-mvar"),
        (a.dynamics.is_some(), "--dynamics"),
        (a.rho.is_some(), "--rho"),
        (a.walk_step.is_some(), "--walk-step"),
        (a.der_buses.is_some(), "--der-buses"),
        (a.sensors.is_some(), "--sensors"),
        (a.meter_std.is_some(), "--meter-std"),
        (a.der_step_mvar.is_some(), "--der-step-mvar"),
        (a.voltage_unit_pu.is_some(), "--voltage-unit-pu"),
        (a.a_self.is_some(), "--a-self"),
        (a.a_coupling.is_some(), "--a-coupling"),
        (a.load_fluctuation.is_some(), "--load-fluctuation"),
        (a.noise_floor_std_pu.is_some(), "--noise-floor-std-pu"),
        (a.load_step.is_some(), "--load-step"),
        (a.deviation_weight.is_some(), "--deviation-weight"),
        (a.der_cost.is_some(), "--der-cost"),
        (a.window.is_some(), "--window"),
        (a.slots_per_step.is_some(), "--slots-per-step"),
        (a.runs.is_some(), "--runs"),
        (a.seed.is_some(), "--seed"),
    ];
    if let Some((_, flag)) = model_flags.iter().find(|(given, _)| *given) {
        return Err(Failure::input(format!(
            "gridpoll: feeder: {flag} applies to --matpower (a three-phase feeder has no \
             closed-loop model yet)"
        )));
    }
    if let Some(p) = &a.out {
        crate::output::atomic::check(p, a.force, &[script], "--out").map_err(Failure::input)?;
    }
    if let Some(p) = &a.positive_sequence {
        check_case_name(p)?;
        crate::output::atomic::check(p, a.force, &[script], "--positive-sequence")
            .map_err(Failure::input)?;
        if a.out.as_deref() == Some(p.as_path()) {
            return Err(Failure::input(format!(
                "gridpoll: --positive-sequence {}: is also --out; name two files",
                p.display()
            )));
        }
    }
    if let Some(n) = &a.name {
        if n.trim().is_empty() || n.contains(['\n', '\r']) {
            return Err(Failure::input(format!(
                "gridpoll: feeder: --name {:?}: must be a non-empty name on one line",
                crate::util::text::one_line(n)
            )));
        }
    }
    let horizon = a.horizon.unwrap_or(96);
    crate::scenario::check_horizon(horizon as i64)
        .map_err(|(_, m)| Failure::input(format!("gridpoll: feeder: --horizon: {m}")))?;
    let file = script.display().to_string();
    let f = crate::feeder::opendss::load_feeder(script)
        .map_err(|e| Failure::input(format!("gridpoll: feeder: {e}")))?;
    if let Some(out) = &a.out {
        let name = a.name.clone().unwrap_or_else(|| f.circuit.name.clone());
        let text = crate::feeder::opendss::scenario_toml(
            &name,
            &case_path_from(script, Some(out)),
            horizon,
        );
        // What is written must be a scenario `gridpoll check` accepts, its
        // script found from where it is written.
        let label = out.display().to_string();
        let dir = out.parent().map(Path::to_path_buf).unwrap_or_default();
        crate::scenario::Scenario::parse_in(&label, &text, &dir)
            .map_err(|e| Failure::input(e.to_string()))?;
        crate::output::atomic::write(out, text.as_bytes())
            .map_err(|m| Failure::input(m.replacen("gridpoll: ", "gridpoll: --out: ", 1)))?;
    }
    if let Some(out) = &a.positive_sequence {
        write_positive_sequence(&f, script, out)?;
    }
    if a.json {
        let mut v = three_phase::three_phase_json(&f, &file, true);
        v["out"] = a
            .out
            .as_ref()
            .map_or(serde_json::Value::Null, |p| p.display().to_string().into());
        return emit(&json_text(&v));
    }
    emit(&format!(
        "{}{}",
        three_phase::three_phase_text(&f, &file),
        three_phase::node_voltage_table(&f)
    ))
}

/// The system base of the written equivalent: the order of a distribution
/// feeder's load (IEEE 123 draws 3.5 MW), as MATPOWER's distribution cases use.
const SEQUENCE_BASE_MVA: f64 = 10.0;

/// A MATPOWER case is a `.m` file: MATPOWER and Octave find a case by that
/// name, so another extension is refused before any work.
fn check_case_name(p: &Path) -> Result<(), Failure> {
    let got = p.extension().and_then(|e| e.to_str()).unwrap_or("");
    if got == "m" {
        return Ok(());
    }
    let named = if got.is_empty() {
        "has no extension".to_string()
    } else {
        format!("ends in .{got}")
    };
    Err(Failure::input(format!(
        "gridpoll: --positive-sequence {}: writes a MATPOWER case, and the name {named}; name it .m",
        p.display()
    )))
}

/// Writes the balanced single-phase equivalent of `f` to `out`, after
/// checking that gridpoll's own MATPOWER reader takes it as a radial feeder.
fn write_positive_sequence(
    f: &crate::feeder::opendss::ThreePhaseFeeder,
    script: &Path,
    out: &Path,
) -> Result<(), Failure> {
    use crate::feeder::phased::{matpower_name, matpower_text, positive_sequence, TapColumn};
    let fail = |m: String| Failure::input(format!("gridpoll: --positive-sequence: {m}"));
    let mut ps = positive_sequence(&f.imported.network, SEQUENCE_BASE_MVA).map_err(fail)?;
    let ratios: Vec<String> = ps
        .branches
        .iter()
        .filter(|b| b.ratio != 1.0)
        .map(|b| format!("{}-{} t = {}", b.from + 1, b.to + 1, 1.0 / b.ratio))
        .collect();
    // The regulators' taps become voltage bases: the reader takes nominal
    // ratios only, and an ideal ratio is a change of base.
    let scale = ps.fold_ratios();
    let targets: Vec<String> = scale[1..].iter().map(|s| format!("{}", 1.0 / s)).collect();
    let stem = out.file_stem().and_then(|s| s.to_str()).unwrap_or("case");
    let file_name = out.file_name().and_then(|s| s.to_str()).unwrap_or(stem);
    let notes =
        [
            format!(
                "Written by `gridpoll feeder --opendss {} --positive-sequence {file_name}`.",
                script.display()
            ),
            "The reduction is documented in src/feeder/phased/sequence.rs: loads, capacitors and \
         line charging are totals over phases; a line is its z1 (mean self minus mean mutual), \
         a k-phase lateral (3/k^2) a'Za; transformers and regulators are projected on balanced \
         base voltages."
                .to_string(),
            "Loads are the nominal P and Q at constant power (the script's load models are not \
         kept); the source is an ideal slack."
                .to_string(),
            format!(
            "The regulators' ratios ({}) are folded into the buses' voltage bases (baseKV below \
             is the nominal base times the boosts on the bus's path, every TAP 1): the same \
             network, in per unit of those bases. A voltage of 1.0 p.u. of the nominal base is, \
             per non-slack bus in bus order, v_ref = [{}].",
            if ratios.is_empty() { "none".to_string() } else { ratios.join(", ") },
            targets.join(", ")
        ),
        ];
    let text = matpower_text(&ps, &matpower_name(stem), &notes, TapColumn::Nominal);
    let label = out.display().to_string();
    let case = crate::feeder::parse_case(&text, &label).map_err(|e| fail(e.to_string()))?;
    crate::feeder::feeder_from_case(&case).map_err(|e| fail(e.to_string()))?;
    crate::output::atomic::write(out, text.as_bytes())
        .map_err(|m| Failure::input(m.replacen("gridpoll: ", "gridpoll: --positive-sequence: ", 1)))
}
