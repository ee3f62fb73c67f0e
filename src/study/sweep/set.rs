//! The `--set PATH=VALUES` grammar: a path into the scenario's TOML (0-based indices, as the
//! scenario errors spell it), a list or a range of numbers, and their assignment to the document.

use super::*;

/// A value of a swept field, kept as the user typed it (integer or float).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Num {
    /// An integer (`3`).
    Int(i64),
    /// A float (`0.5`).
    Float(f64),
}

impl Num {
    pub(super) fn json(self) -> Value {
        match self {
            Num::Int(i) => json!(i),
            Num::Float(f) => json!(f),
        }
    }
    pub(super) fn text(self) -> String {
        match self {
            Num::Int(i) => i.to_string(),
            Num::Float(f) => format!("{f}"),
        }
    }
    pub(super) fn as_f64(self) -> f64 {
        match self {
            Num::Int(i) => i as f64,
            Num::Float(f) => f,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub(super) enum Seg {
    Key(String),
    Index(usize),
}

/// One `--set PATH=v1,v2,…`.
#[derive(Clone, Debug, PartialEq)]
pub struct SetSpec {
    /// The path as written.
    pub path: String,
    pub(super) segs: Vec<Seg>,
    /// The values, in order.
    pub values: Vec<Num>,
}

/// Parses `PATH=v1,v2,…` (values may be `lo:hi:step` ranges).
pub fn parse_set(arg: &str) -> Result<SetSpec, String> {
    let (path, list) = arg.split_once('=').ok_or_else(|| {
        format!(
            "--set {}: expected PATH=v1,v2,… (e.g. schedule.window=1:8:1)",
            one_line(arg)
        )
    })?;
    let path = path.trim().to_string();
    let named = one_line(&path);
    let segs = parse_path(&path).map_err(|m| format!("--set {named}: {m}"))?;
    let mut values = Vec::new();
    for item in list.split(',') {
        let item = item.trim();
        if item.is_empty() {
            return Err(format!(
                "--set {named}: empty value in '{}'",
                one_line(list)
            ));
        }
        if item.contains(':') {
            values.extend(parse_range(item).map_err(|m| format!("--set {named}: {m}"))?);
        } else {
            values.push(parse_num(item).map_err(|m| format!("--set {named}: {m}"))?);
        }
        if values.len() > MAX_POINTS {
            return Err(format!("--set {named}: more than {MAX_POINTS} values"));
        }
    }
    Ok(SetSpec { path, segs, values })
}

pub(super) fn parse_path(path: &str) -> Result<Vec<Seg>, String> {
    let mut segs = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if key.is_empty()
            || !key
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(format!(
                "'{}' is not a key (paths look like schedule.window or sensors[2].R[0][0])",
                one_line(part)
            ));
        }
        segs.push(Seg::Key(key.to_string()));
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .filter(|_| rest.starts_with('['))
                .ok_or_else(|| {
                    format!("'{}': malformed index (write name[0][1])", one_line(part))
                })?;
            let idx: usize = rest[1..close].parse().map_err(|_| {
                format!(
                    "'{}': index '{}' is not a number from 0",
                    one_line(part),
                    one_line(&rest[1..close])
                )
            })?;
            segs.push(Seg::Index(idx));
            rest = &rest[close + 1..];
        }
    }
    Ok(segs)
}

pub(super) fn parse_num(s: &str) -> Result<Num, String> {
    if let Ok(i) = s.parse::<i64>() {
        return Ok(Num::Int(i));
    }
    match s.parse::<f64>() {
        Ok(f) if f.is_finite() => Ok(Num::Float(f)),
        _ => Err(format!("'{}' is not a finite number", one_line(s))),
    }
}

/// Decimals written after the point (None with an exponent: no rounding).
pub(super) fn decimals(s: &str) -> Option<usize> {
    if s.contains(['e', 'E']) {
        return None;
    }
    Some(s.split_once('.').map_or(0, |(_, d)| d.len()))
}

pub(super) fn parse_range(s: &str) -> Result<Vec<Num>, String> {
    let parts: Vec<&str> = s.split(':').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("range '{}' must be lo:hi:step", one_line(s)));
    }
    let (lo, hi, step) = (
        parse_num(parts[0])?,
        parse_num(parts[1])?,
        parse_num(parts[2])?,
    );
    let never = || {
        format!(
            "range '{}': step {} never reaches {}",
            one_line(s),
            step.text(),
            hi.text()
        )
    };
    let too_many = || format!("range '{}' has more than {MAX_POINTS} values", one_line(s));
    if let (Num::Int(l), Num::Int(h), Num::Int(st)) = (lo, hi, step) {
        // Exactly, in i128: in f64, 2^63 − 1000 and 2^63 − 1 are the same
        // number, and lo + i·step may overflow i64 on the way.
        let (l, h, st) = (i128::from(l), i128::from(h), i128::from(st));
        if st == 0 || (h - l) * st.signum() < 0 {
            return Err(never());
        }
        let count = (h - l) / st + 1;
        if count > MAX_POINTS as i128 {
            return Err(too_many());
        }
        // Every value lies between lo and hi, so it fits in an i64.
        return Ok((0..count)
            .map(|i| Num::Int(i64::try_from(l + i * st).expect("between lo and hi")))
            .collect());
    }
    let (l, h, st) = (lo.as_f64(), hi.as_f64(), step.as_f64());
    if st == 0.0 || (h - l) * st < 0.0 {
        return Err(never());
    }
    let count = ((h - l) / st + 1e-9).floor() + 1.0;
    if count > MAX_POINTS as f64 {
        return Err(too_many());
    }
    let count = count as usize;
    // lo + i·step, rounded to the decimals the user wrote, so 0:0.5:0.1 gives
    // 0.3 and not 0.30000000000000004.
    let dec = parts
        .iter()
        .map(|p| decimals(p))
        .try_fold(0, |a, d| d.map(|d| a.max(d)));
    Ok((0..count)
        .map(|i| {
            let v = l + i as f64 * st;
            Num::Float(match dec {
                Some(d) => format!("{v:.d$}").parse().unwrap_or(v),
                None => v,
            })
        })
        .collect())
}

/// The field `spec` addresses in `doc`, created (as `value`) if its last key
/// is missing; checks the path and that the field is a number.
pub(super) fn assign(doc: &mut toml::Value, spec: &SetSpec, value: Num) -> Result<(), String> {
    let mut cur = doc;
    let mut prefix = String::new();
    let last = spec.segs.len() - 1;
    for (k, seg) in spec.segs.iter().enumerate() {
        match seg {
            Seg::Key(key) => {
                let here = if prefix.is_empty() {
                    key.clone()
                } else {
                    format!("{prefix}.{key}")
                };
                let table = cur
                    .as_table_mut()
                    .ok_or_else(|| format!("{prefix} is not a table, so it has no key {key}"))?;
                if !table.contains_key(key) {
                    if k == last {
                        // A key the file leaves at its default (schedule.window);
                        // an unknown one is rejected by the scenario parser.
                        table.insert(key.clone(), toml_num(value));
                        return Ok(());
                    }
                    if matches!(spec.segs[k + 1], Seg::Key(_)) {
                        table.insert(key.clone(), toml::Value::Table(Default::default()));
                    } else {
                        return Err(format!("no {here} in the scenario"));
                    }
                }
                cur = table.get_mut(key).expect("present");
                prefix = here;
            }
            Seg::Index(i) => {
                let arr = cur
                    .as_array_mut()
                    .ok_or_else(|| format!("{prefix} is not a list, so it has no entry [{i}]"))?;
                let len = arr.len();
                if *i >= len {
                    return Err(format!(
                        "no {prefix}[{i}] ({prefix} has {len} {}; paths count from 0)",
                        if len == 1 { "entry" } else { "entries" }
                    ));
                }
                cur = &mut arr[*i];
                prefix = format!("{prefix}[{i}]");
            }
        }
    }
    *cur = match (&*cur, value) {
        (toml::Value::Integer(_), Num::Int(_)) | (toml::Value::Float(_), Num::Float(_)) => {
            toml_num(value)
        }
        (toml::Value::Float(_), Num::Int(i)) => toml::Value::Float(i as f64),
        (toml::Value::Integer(_), Num::Float(f)) => {
            if f.fract() == 0.0 && f.abs() < 9.0e15 {
                toml::Value::Integer(f as i64)
            } else {
                return Err(format!("{prefix} is an integer; {f} is not"));
            }
        }
        (other, _) => {
            let what = match other {
                toml::Value::Array(_) => "a list (address one entry, e.g. R[0][0])",
                toml::Value::Table(_) => "a table",
                toml::Value::String(_) => "a string",
                toml::Value::Boolean(_) => "a boolean",
                _ => "not a number",
            };
            return Err(format!("{prefix} is {what}, not a number"));
        }
    };
    Ok(())
}

pub(super) fn toml_num(v: Num) -> toml::Value {
    match v {
        Num::Int(i) => toml::Value::Integer(i),
        Num::Float(f) => toml::Value::Float(f),
    }
}
