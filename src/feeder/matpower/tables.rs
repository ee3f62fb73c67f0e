//! The typed tables of a case (`mpc.bus`, `mpc.gen`, `mpc.branch`) from the
//! interpreted matrices: column checks, bus numbers, finiteness of every
//! column a power flow reads, the format version.

use super::interp::{Mat, Parsed, Value};
use super::lex::Fail;
use super::{BusType, Case, CaseBranch, CaseBus, CaseGen};

/// The typed tables, with the statement checks MATPOWER's loadcase makes.
pub(super) fn tables(p: Parsed, file: &str) -> Result<Case, Fail> {
    let last = p.last_line;
    let version = match p.fields.get("version") {
        Some(Value::Str(s)) => s.clone(),
        Some(Value::Mat(m)) if m.is_scalar() => m.data[0].to_string(),
        _ => {
            return Err((
                1,
                "no `mpc.version = '2';`: gridpoll reads MATPOWER case format version 2 \
                 (convert a version 1 case with MATPOWER's savecase)"
                    .into(),
            ))
        }
    };
    let vline = p.field_line.get("version").copied().unwrap_or(1);
    if version.trim() != "2" {
        return Err((
            vline,
            format!(
                "case format version '{version}' is not supported; gridpoll reads version 2 \
                 (convert with MATPOWER's savecase)"
            ),
        ));
    }
    let scalar = |name: &str| -> Result<(f64, usize), Fail> {
        let line = p.field_line.get(name).copied().unwrap_or(last);
        match p.fields.get(name) {
            Some(Value::Mat(m)) if m.is_scalar() => Ok((m.data[0], line)),
            Some(_) => Err((line, format!("mpc.{name} must be a scalar"))),
            None => Err((last, format!("the case defines no mpc.{name}"))),
        }
    };
    let (base_mva, bline) = scalar("baseMVA")?;
    if !(base_mva.is_finite() && base_mva > 0.0) {
        return Err((
            bline,
            format!("mpc.baseMVA must be positive and finite ({base_mva})"),
        ));
    }
    let table = |name: &str, min_cols: usize, columns: &str| -> Result<(&Mat, &[usize]), Fail> {
        let line = p.field_line.get(name).copied().unwrap_or(last);
        let m = match p.fields.get(name) {
            Some(Value::Mat(m)) => m,
            Some(Value::Str(_)) => return Err((line, format!("mpc.{name} must be a matrix"))),
            None => return Err((last, format!("the case defines no mpc.{name}"))),
        };
        if m.rows == 0 {
            return Err((line, format!("mpc.{name} has no rows")));
        }
        if m.cols < min_cols {
            return Err((
                line,
                format!(
                    "mpc.{name} has {} columns; gridpoll needs at least {min_cols} \
                     ({columns}) to read it",
                    m.cols
                ),
            ));
        }
        let lines = p.row_lines.get(name).map_or(&[][..], Vec::as_slice);
        Ok((m, lines))
    };
    let row_line = |lines: &[usize], r: usize, fallback: usize| -> usize {
        lines.get(r).copied().unwrap_or(fallback)
    };

    let (bus, blines) = table("bus", 13, "BUS_I … VMIN")?;
    let bus_line = p.field_line.get("bus").copied().unwrap_or(last);
    let mut buses = Vec::with_capacity(bus.rows);
    for r in 0..bus.rows {
        let line = row_line(blines, r, bus_line);
        let row = &bus.data[r * bus.cols..(r + 1) * bus.cols];
        let get = |c: usize, name: &str| finite(row[c - 1], line, "mpc.bus", name);
        let number = bus_number(row[0], line, "mpc.bus", "BUS_I")?;
        let kind = match get(2, "BUS_TYPE")? {
            1.0 => BusType::Pq,
            2.0 => BusType::Pv,
            3.0 => BusType::Ref,
            4.0 => BusType::Isolated,
            t => {
                return Err((
                    line,
                    format!("mpc.bus: BUS_TYPE {t} of bus {number} is not 1, 2, 3 or 4"),
                ))
            }
        };
        buses.push(CaseBus {
            number,
            kind,
            pd: get(3, "PD")?,
            qd: get(4, "QD")?,
            gs: get(5, "GS")?,
            bs: get(6, "BS")?,
            vm: get(8, "VM")?,
            va: get(9, "VA")?,
            base_kv: get(10, "BASE_KV")?,
            vmax: row[11],
            vmin: row[12],
            line,
        });
    }

    let (gen, glines) = table("gen", 8, "GEN_BUS … GEN_STATUS")?;
    let gen_line = p.field_line.get("gen").copied().unwrap_or(last);
    let mut gens = Vec::with_capacity(gen.rows);
    for r in 0..gen.rows {
        let line = row_line(glines, r, gen_line);
        let row = &gen.data[r * gen.cols..(r + 1) * gen.cols];
        let get = |c: usize, name: &str| finite(row[c - 1], line, "mpc.gen", name);
        gens.push(CaseGen {
            bus: bus_number(row[0], line, "mpc.gen", "GEN_BUS")?,
            pg: get(2, "PG")?,
            qg: get(3, "QG")?,
            qmax: get(4, "QMAX")?,
            qmin: get(5, "QMIN")?,
            vg: get(6, "VG")?,
            in_service: get(8, "GEN_STATUS")? > 0.0,
            line,
        });
    }

    let (br, rlines) = table("branch", 11, "F_BUS … BR_STATUS")?;
    let br_line = p.field_line.get("branch").copied().unwrap_or(last);
    let mut branches = Vec::with_capacity(br.rows);
    for r in 0..br.rows {
        let line = row_line(rlines, r, br_line);
        let row = &br.data[r * br.cols..(r + 1) * br.cols];
        let get = |c: usize, name: &str| finite(row[c - 1], line, "mpc.branch", name);
        let status = get(11, "BR_STATUS")?;
        let ratio = get(9, "TAP")?;
        branches.push(CaseBranch {
            from: bus_number(row[0], line, "mpc.branch", "F_BUS")?,
            to: bus_number(row[1], line, "mpc.branch", "T_BUS")?,
            r: get(3, "BR_R")?,
            x: get(4, "BR_X")?,
            b: get(5, "BR_B")?,
            ratio: if ratio == 0.0 { 1.0 } else { ratio },
            angle: get(10, "SHIFT")?,
            in_service: status > 0.0,
            line,
        });
    }
    let mut ignored = p.ignored;
    ignored.sort_by_key(|(_, l)| *l);
    ignored.dedup();
    Ok(Case {
        file: file.to_string(),
        name: p.name,
        base_mva,
        buses,
        gens,
        branches,
        applied: p.applied,
        ignored,
    })
}

fn finite(v: f64, line: usize, table: &str, column: &str) -> Result<f64, Fail> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err((
            line,
            format!("{table}: column {column} is not finite ({v})"),
        ))
    }
}

fn bus_number(v: f64, line: usize, table: &str, column: &str) -> Result<usize, Fail> {
    if v >= 1.0 && v.fract() == 0.0 && v <= 1e9 {
        Ok(v as usize)
    } else {
        Err((
            line,
            format!("{table}: column {column} = {v} is not a bus number (a positive integer)"),
        ))
    }
}
