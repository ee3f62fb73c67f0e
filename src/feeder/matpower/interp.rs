//! The part of MATLAB that MATPOWER case files use, evaluated statement by
//! statement: assignments of matrices, strings and scalars to `mpc` fields
//! and variables, indexed writes into the `mpc` matrices, `idx_*` name
//! lists, element-wise arithmetic and the elementary functions. Anything
//! else is an error with its line.
//!
//! One file of about a thousand lines, on purpose: values, expressions and
//! statements are one small interpreter whose evaluation rules (shapes,
//! broadcasting, indexed growth, the limits on sizes) refer to each other;
//! the lexer and the table decoding live beside it.

use std::collections::HashMap;

use super::lex::{describe, Fail, Tok, Token};
use super::{Applied, MAX_COLS, MAX_DEPTH, MAX_ROWS};

// ---------------------------------------------------------------------------
// Values
// ---------------------------------------------------------------------------

/// A real matrix, row-major (a scalar is 1 × 1).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Mat {
    pub(super) rows: usize,
    pub(super) cols: usize,
    pub(super) data: Vec<f64>,
}

impl Mat {
    fn scalar(v: f64) -> Mat {
        Mat {
            rows: 1,
            cols: 1,
            data: vec![v],
        }
    }
    pub(super) fn is_scalar(&self) -> bool {
        self.rows == 1 && self.cols == 1
    }
    fn map(mut self, f: impl Fn(f64) -> f64) -> Mat {
        self.data.iter_mut().for_each(|x| *x = f(*x));
        self
    }
}

#[derive(Debug, Clone, PartialEq)]
pub(super) enum Value {
    Mat(Mat),
    Str(String),
}

/// Column numbers that `idx_bus`, `idx_brch`, `idx_gen` and `idx_cost` hand
/// out, in their output order (MATPOWER's CASEFORMAT).
fn index_function(name: &str) -> Option<&'static [f64]> {
    const BUS: [f64; 21] = [
        1., 2., 3., 4., // PQ PV REF NONE
        1., 2., 3., 4., 5., 6., 7., 8., 9., 10., 11., 12., 13., // BUS_I .. VMIN
        14., 15., 16., 17., // LAM_P LAM_Q MU_VMAX MU_VMIN
    ];
    const BRANCH: [f64; 21] = [
        1., 2., 3., 4., 5., 6., 7., 8., 9., 10., 11., // F_BUS .. BR_STATUS
        14., 15., 16., 17., 18., 19., // PF QF PT QT MU_SF MU_ST
        12., 13., 20., 21., // ANGMIN ANGMAX MU_ANGMIN MU_ANGMAX
    ];
    const GEN: [f64; 25] = [
        1., 2., 3., 4., 5., 6., 7., 8., 9., 10., // GEN_BUS .. PMIN
        22., 23., 24., 25., // MU_PMAX MU_PMIN MU_QMAX MU_QMIN
        11., 12., 13., 14., 15., 16., 17., 18., 19., 20., 21., // PC1 .. APF
    ];
    const COST: [f64; 7] = [1., 2., 1., 2., 3., 4., 5.]; // PW_LINEAR POLYNOMIAL MODEL..COST
    match name {
        "idx_bus" => Some(&BUS),
        "idx_brch" => Some(&BRANCH),
        "idx_gen" => Some(&GEN),
        "idx_cost" => Some(&COST),
        _ => None,
    }
}

/// The names MATPOWER's `define_constants` script defines, per index function.
const DEFINE_CONSTANTS: [(&str, &[&str]); 4] = [
    (
        "idx_bus",
        &[
            "PQ", "PV", "REF", "NONE", "BUS_I", "BUS_TYPE", "PD", "QD", "GS", "BS", "BUS_AREA",
            "VM", "VA", "BASE_KV", "ZONE", "VMAX", "VMIN", "LAM_P", "LAM_Q", "MU_VMAX", "MU_VMIN",
        ],
    ),
    (
        "idx_brch",
        &[
            "F_BUS",
            "T_BUS",
            "BR_R",
            "BR_X",
            "BR_B",
            "RATE_A",
            "RATE_B",
            "RATE_C",
            "TAP",
            "SHIFT",
            "BR_STATUS",
            "PF",
            "QF",
            "PT",
            "QT",
            "MU_SF",
            "MU_ST",
            "ANGMIN",
            "ANGMAX",
            "MU_ANGMIN",
            "MU_ANGMAX",
        ],
    ),
    (
        "idx_gen",
        &[
            "GEN_BUS",
            "PG",
            "QG",
            "QMAX",
            "QMIN",
            "VG",
            "MBASE",
            "GEN_STATUS",
            "PMAX",
            "PMIN",
            "MU_PMAX",
            "MU_PMIN",
            "MU_QMAX",
            "MU_QMIN",
            "PC1",
            "PC2",
            "QC1MIN",
            "QC1MAX",
            "QC2MIN",
            "QC2MAX",
            "RAMP_AGC",
            "RAMP_10",
            "RAMP_30",
            "RAMP_Q",
            "APF",
        ],
    ),
    (
        "idx_cost",
        &[
            "PW_LINEAR",
            "POLYNOMIAL",
            "MODEL",
            "STARTUP",
            "SHUTDOWN",
            "NCOST",
            "COST",
        ],
    ),
];

/// Elementary functions a case file may call, element-wise.
fn function(name: &str) -> Option<fn(f64) -> f64> {
    Some(match name {
        "sqrt" => f64::sqrt,
        "abs" => f64::abs,
        "exp" => f64::exp,
        "log" => f64::ln,
        "log10" => f64::log10,
        "sin" => f64::sin,
        "cos" => f64::cos,
        "tan" => f64::tan,
        "asin" => f64::asin,
        "acos" => f64::acos,
        "atan" => f64::atan,
        "round" => f64::round,
        "floor" => f64::floor,
        "ceil" => f64::ceil,
        _ => return None,
    })
}

// ---------------------------------------------------------------------------
// Interpreter
// ---------------------------------------------------------------------------

/// What the statements of a case file leave behind.
pub(super) struct Parsed {
    /// `mpc.X` by name.
    pub(super) fields: HashMap<String, Value>,
    /// Line of the (last) definition of each field.
    pub(super) field_line: HashMap<String, usize>,
    /// Source line of every row of each matrix field.
    pub(super) row_lines: HashMap<String, Vec<usize>>,
    /// From `function mpc = NAME`.
    pub(super) name: Option<String>,
    /// Indexed writes into the matrices, in order.
    pub(super) applied: Vec<Applied>,
    /// Fields a power flow does not read, with their lines.
    pub(super) ignored: Vec<(String, usize)>,
    /// Line of the end of the file.
    pub(super) last_line: usize,
}

/// Evaluates every statement of the token stream.
pub(super) fn run(text: &str, toks: &[Token]) -> Result<Parsed, Fail> {
    let mut it = Interp {
        text,
        toks,
        pos: 0,
        depth: 0,
        vars: HashMap::new(),
        fields: HashMap::new(),
        field_line: HashMap::new(),
        row_lines: HashMap::new(),
        name: None,
        applied: Vec::new(),
        ignored: Vec::new(),
    };
    it.run()?;
    Ok(Parsed {
        fields: it.fields,
        field_line: it.field_line,
        row_lines: it.row_lines,
        name: it.name,
        applied: it.applied,
        ignored: it.ignored,
        last_line: toks.last().map_or(1, |t| t.line),
    })
}

struct Interp<'a> {
    text: &'a str,
    toks: &'a [Token],
    pos: usize,
    depth: usize,
    vars: HashMap<String, Value>,
    fields: HashMap<String, Value>,
    field_line: HashMap<String, usize>,
    /// Source line of every row of each matrix field.
    row_lines: HashMap<String, Vec<usize>>,
    name: Option<String>,
    applied: Vec<Applied>,
    ignored: Vec<(String, usize)>,
}

/// Where an expression is parsed: inside `[ ]` whitespace separates elements;
/// inside `mpc.X( )` `:` and `end` have their indexing meaning.
#[derive(Clone, Copy, PartialEq)]
enum Ctx {
    Plain,
    Matrix,
    Index(usize),
}

/// One index of `mpc.X(rows, cols)`.
enum Index {
    All,
    List(Vec<usize>),
}

const FIELDS_READ: [&str; 5] = ["version", "baseMVA", "bus", "gen", "branch"];

impl Interp<'_> {
    fn peek(&self) -> &Token {
        &self.toks[self.pos]
    }
    fn peek_at(&self, k: usize) -> &Token {
        &self.toks[(self.pos + k).min(self.toks.len() - 1)]
    }
    fn next(&mut self) -> Token {
        let t = self.toks[self.pos].clone();
        if self.pos + 1 < self.toks.len() {
            self.pos += 1;
        }
        t
    }
    fn line(&self) -> usize {
        self.peek().line
    }
    fn expect(&mut self, want: &Tok, what: &str) -> Result<Token, Fail> {
        if &self.peek().tok == want {
            Ok(self.next())
        } else {
            Err((
                self.line(),
                format!("expected {what}, found {}", describe(&self.peek().tok)),
            ))
        }
    }
    fn enter(&mut self) -> Result<(), Fail> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err((
                self.line(),
                format!("expression nested more than {MAX_DEPTH} levels deep"),
            ));
        }
        Ok(())
    }
    fn leave(&mut self) {
        self.depth -= 1;
    }

    fn run(&mut self) -> Result<(), Fail> {
        loop {
            match &self.peek().tok {
                Tok::Eof => return Ok(()),
                Tok::Newline | Tok::Semi | Tok::Comma => {
                    self.next();
                }
                _ => self.statement()?,
            }
        }
    }

    /// The statement ends here: `;`, `,`, a newline or the end of the file.
    fn end_statement(&mut self) -> Result<(), Fail> {
        match self.peek().tok {
            Tok::Semi | Tok::Comma | Tok::Newline | Tok::Eof => {
                self.next();
                Ok(())
            }
            ref t => Err((
                self.line(),
                format!("expected the end of the statement, found {}", describe(t)),
            )),
        }
    }

    fn statement(&mut self) -> Result<(), Fail> {
        let first = self.peek().clone();
        match &first.tok {
            Tok::Ident(w) if w == "function" => {
                self.next();
                // function mpc = NAME
                let out = self.ident("the output name after `function`")?;
                self.expect(&Tok::Assign, "`=` in the function line")?;
                let name = self.ident("the function name")?;
                if out != "mpc" {
                    return Err((
                        first.line,
                        format!("the case function returns `{out}`; MATPOWER cases return `mpc`"),
                    ));
                }
                self.name = Some(name);
                self.end_statement()
            }
            Tok::Ident(w) if w == "mpc" => self.mpc_statement(),
            Tok::LBrack => self.index_names(),
            Tok::Ident(w) if w == "define_constants" => {
                self.next();
                for (f, names) in DEFINE_CONSTANTS {
                    let cols = index_function(f).expect("a known index function");
                    for (n, c) in names.iter().zip(cols) {
                        self.vars
                            .insert((*n).to_string(), Value::Mat(Mat::scalar(*c)));
                    }
                }
                self.end_statement()
            }
            Tok::Ident(w)
                if matches!(
                    w.as_str(),
                    "if" | "for" | "while" | "switch" | "try" | "eval" | "load" | "global"
                ) =>
            {
                Err((
                    first.line,
                    format!(
                        "`{w}` statements are not supported in a case file; \
                         write the tables out or convert the case with MATPOWER's savecase"
                    ),
                ))
            }
            Tok::Ident(w) if (w == "end" || w == "return") && self.rest_is_blank() => {
                // The closing `end` of the function, or a final `return`.
                self.next();
                Ok(())
            }
            Tok::Ident(name) if self.peek_at(1).tok == Tok::Assign => {
                let name = name.clone();
                self.next();
                self.next();
                let v = self.rhs()?;
                self.end_statement()?;
                self.vars.insert(name, v);
                Ok(())
            }
            _ => Err((
                first.line,
                format!(
                    "cannot interpret this statement (it starts with {}); gridpoll reads \
                     assignments to mpc fields and scalar variables only",
                    describe(&first.tok)
                ),
            )),
        }
    }

    fn rest_is_blank(&self) -> bool {
        self.toks[self.pos + 1..]
            .iter()
            .all(|t| matches!(t.tok, Tok::Newline | Tok::Semi | Tok::Comma | Tok::Eof))
    }

    fn ident(&mut self, what: &str) -> Result<String, Fail> {
        match self.next() {
            Token {
                tok: Tok::Ident(s), ..
            } => Ok(s),
            t => Err((
                t.line,
                format!("expected {what}, found {}", describe(&t.tok)),
            )),
        }
    }

    /// `[A, B, …] = idx_bus;` (and `idx_brch`, `idx_gen`, `idx_cost`).
    fn index_names(&mut self) -> Result<(), Fail> {
        let line = self.line();
        self.next();
        let mut names = Vec::new();
        loop {
            match self.next().tok {
                Tok::Ident(s) => names.push(s),
                Tok::Comma => {}
                Tok::RBrack => break,
                t => {
                    return Err((
                        line,
                        format!(
                            "expected a list of names `[A, B] = idx_…`, found {}",
                            describe(&t)
                        ),
                    ))
                }
            }
        }
        self.expect(&Tok::Assign, "`=` after the list of names")?;
        let f = self.ident("idx_bus, idx_brch, idx_gen or idx_cost")?;
        let cols = index_function(&f).ok_or_else(|| {
            (
                line,
                format!("`{f}` is not one of MATPOWER's idx_bus, idx_brch, idx_gen, idx_cost"),
            )
        })?;
        if names.len() > cols.len() {
            return Err((
                line,
                format!(
                    "{f} defines {} names, the statement asks for {}",
                    cols.len(),
                    names.len()
                ),
            ));
        }
        for (n, c) in names.into_iter().zip(cols) {
            self.vars.insert(n, Value::Mat(Mat::scalar(*c)));
        }
        self.end_statement()
    }

    /// `mpc.FIELD = …;` or `mpc.FIELD(rows, cols) = …;`
    fn mpc_statement(&mut self) -> Result<(), Fail> {
        let first = self.next();
        self.expect(&Tok::Dot, "`.` after mpc")?;
        let field = self.ident("a field name after `mpc.`")?;
        if self.peek().tok == Tok::LParen {
            return self.indexed_assignment(&first, field);
        }
        self.expect(&Tok::Assign, &format!("`=` after mpc.{field}"))?;
        if self.peek().tok == Tok::LBrace {
            // A cell array (bus names and the like): not read by a power flow.
            self.skip_cell()?;
            self.end_statement()?;
            self.ignored.push((field, first.line));
            return Ok(());
        }
        let (value, lines) = if self.peek().tok == Tok::LBrack {
            let (m, lines) = self.matrix_literal()?;
            (Value::Mat(m), lines)
        } else {
            (self.rhs()?, Vec::new())
        };
        self.end_statement()?;
        if !FIELDS_READ.contains(&field.as_str()) {
            self.ignored.push((field.clone(), first.line));
        }
        self.row_lines.insert(field.clone(), lines);
        self.field_line.insert(field.clone(), first.line);
        self.fields.insert(field, value);
        Ok(())
    }

    fn skip_cell(&mut self) -> Result<(), Fail> {
        let line = self.line();
        let mut depth = 0usize;
        loop {
            match self.next().tok {
                Tok::LBrace => depth += 1,
                Tok::RBrace => {
                    depth -= 1;
                    if depth == 0 {
                        return Ok(());
                    }
                }
                Tok::Eof => return Err((line, "`{` is never closed by `}`".into())),
                _ => {}
            }
        }
    }

    fn indexed_assignment(&mut self, first: &Token, field: String) -> Result<(), Fail> {
        let line = first.line;
        let target = match self.fields.get(&field) {
            Some(Value::Mat(m)) => m.clone(),
            Some(Value::Str(_)) => {
                return Err((line, format!("mpc.{field} is a string, not a matrix")))
            }
            None => {
                return Err((
                    line,
                    format!("mpc.{field} is assigned by index before it is defined"),
                ))
            }
        };
        let (ri, ci) = self.indices(&target, &field)?;
        self.expect(&Tok::Assign, "`=` after the index")?;
        let value = match self.rhs()? {
            Value::Mat(m) => m,
            Value::Str(_) => return Err((line, "cannot assign a string into a matrix".into())),
        };
        let last_end = self.toks[self.pos.saturating_sub(1)].end;
        self.end_statement()?;
        let rows: Vec<usize> = match ri {
            Index::All => (0..target.rows).collect(),
            Index::List(v) => v,
        };
        let cols: Vec<usize> = match ci {
            Index::All => (0..target.cols).collect(),
            Index::List(v) => v,
        };
        if !value.is_scalar() && (value.rows != rows.len() || value.cols != cols.len()) {
            return Err((
                line,
                format!(
                    "the right-hand side is {}×{} but the index of mpc.{field} selects {}×{}",
                    value.rows,
                    value.cols,
                    rows.len(),
                    cols.len()
                ),
            ));
        }
        let mut m = target;
        for (a, &r) in rows.iter().enumerate() {
            for (b, &c) in cols.iter().enumerate() {
                let v = if value.is_scalar() {
                    value.data[0]
                } else {
                    value.data[a * value.cols + b]
                };
                m.data[r * m.cols + c] = v;
            }
        }
        let text = self.text[first.start..last_end]
            .split_whitespace()
            .filter(|w| !w.starts_with("..."))
            .collect::<Vec<_>>()
            .join(" ");
        self.applied.push(Applied {
            line,
            text,
            target: field.clone(),
            entries: rows.len() * cols.len(),
        });
        self.fields.insert(field, Value::Mat(m));
        Ok(())
    }

    /// `(rows, cols)` of `mpc.X`, 0-based, checked against its size.
    fn indices(&mut self, m: &Mat, field: &str) -> Result<(Index, Index), Fail> {
        let line = self.line();
        self.expect(&Tok::LParen, "`(`")?;
        let r = self.index(m.rows, field, "row")?;
        if self.peek().tok != Tok::Comma {
            return Err((
                line,
                format!(
                    "mpc.{field}(…) needs two indices (rows, columns); linear indexing is not \
                     supported"
                ),
            ));
        }
        self.next();
        let c = self.index(m.cols, field, "column")?;
        self.expect(&Tok::RParen, "`)` after the indices")?;
        Ok((r, c))
    }

    fn index(&mut self, size: usize, field: &str, what: &str) -> Result<Index, Fail> {
        let line = self.line();
        if self.peek().tok == Tok::Colon && matches!(self.peek_at(1).tok, Tok::Comma | Tok::RParen)
        {
            self.next();
            return Ok(Index::All);
        }
        let v = self.range(Ctx::Index(size))?;
        let mut out = Vec::with_capacity(v.data.len());
        for &x in &v.data {
            if !(x >= 1.0 && x.fract() == 0.0 && x <= size as f64) {
                return Err((
                    line,
                    format!(
                        "{what} index {x} of mpc.{field} is not an integer in 1..{size} \
                         (mpc.{field} is never enlarged by an assignment here)"
                    ),
                ));
            }
            out.push(x as usize - 1);
        }
        Ok(Index::List(out))
    }

    /// `a`, `a:b` or `a:s:b` (inside an index).
    fn range(&mut self, ctx: Ctx) -> Result<Mat, Fail> {
        let line = self.line();
        let a = self.expr(ctx)?;
        if self.peek().tok != Tok::Colon {
            return Ok(a);
        }
        self.next();
        let b = self.expr(ctx)?;
        let (step, stop) = if self.peek().tok == Tok::Colon {
            self.next();
            (b, self.expr(ctx)?)
        } else {
            (Mat::scalar(1.0), b)
        };
        let scalar = |m: &Mat| {
            if m.is_scalar() {
                Ok(m.data[0])
            } else {
                Err((line, "range bounds must be scalars".to_string()))
            }
        };
        let (a, s, b) = (scalar(&a)?, scalar(&step)?, scalar(&stop)?);
        if !(a.is_finite() && s.is_finite() && b.is_finite()) || s == 0.0 {
            return Err((line, format!("range {a}:{s}:{b} is not finite")));
        }
        let count = ((b - a) / s).floor() + 1.0;
        if count > MAX_ROWS as f64 {
            return Err((line, format!("range {a}:{s}:{b} is too long")));
        }
        let count = count.max(0.0) as usize;
        let data: Vec<f64> = (0..count).map(|k| a + s * k as f64).collect();
        Ok(Mat {
            rows: 1,
            cols: data.len(),
            data,
        })
    }

    /// The right-hand side of an assignment: a string or an expression
    /// (a bracketed matrix is an expression too).
    fn rhs(&mut self) -> Result<Value, Fail> {
        if let Tok::Str(s) = &self.peek().tok {
            let s = s.clone();
            self.next();
            return Ok(Value::Str(s));
        }
        Ok(Value::Mat(self.expr(Ctx::Plain)?))
    }

    /// `[ … ]`: rows separated by `;` or newlines, elements by `,` or
    /// whitespace; returns the matrix and the line of every row.
    fn matrix_literal(&mut self) -> Result<(Mat, Vec<usize>), Fail> {
        let open = self.expect(&Tok::LBrack, "`[`")?.line;
        self.enter()?;
        let mut data = Vec::new();
        let mut lines = Vec::new();
        let mut cols: Option<(usize, usize)> = None; // (count, line of the first row)
        let mut row: Vec<f64> = Vec::new();
        let mut row_line = 0;
        let mut finish_row = |row: &mut Vec<f64>, row_line: usize| -> Result<(), Fail> {
            if row.is_empty() {
                return Ok(());
            }
            match cols {
                None => cols = Some((row.len(), row_line)),
                Some((c, l)) if c != row.len() => {
                    return Err((
                        row_line,
                        format!(
                            "this row has {} entries, the row at line {l} has {c} \
                             (every row of a matrix needs the same number)",
                            row.len()
                        ),
                    ))
                }
                Some(_) => {}
            }
            if lines.len() >= MAX_ROWS {
                return Err((row_line, format!("more than {MAX_ROWS} rows in one matrix")));
            }
            data.append(row);
            lines.push(row_line);
            Ok(())
        };
        loop {
            let t = self.peek().clone();
            match t.tok {
                Tok::RBrack => {
                    self.next();
                    finish_row(&mut row, row_line)?;
                    break;
                }
                Tok::Semi | Tok::Newline => {
                    self.next();
                    finish_row(&mut row, row_line)?;
                }
                Tok::Comma => {
                    self.next();
                }
                Tok::Eof => {
                    return Err((open, "`[` is never closed by `]`".into()));
                }
                _ => {
                    if row.is_empty() {
                        row_line = t.line;
                        // A row holding an assignment means the `]` is missing.
                        if let Some(eq) = self.toks[self.pos..]
                            .iter()
                            .take_while(|t| {
                                !matches!(t.tok, Tok::Newline | Tok::Semi | Tok::RBrack | Tok::Eof)
                            })
                            .find(|t| t.tok == Tok::Assign)
                        {
                            return Err((
                                open,
                                format!(
                                    "`[` is never closed by `]` (an assignment follows at line {})",
                                    eq.line
                                ),
                            ));
                        }
                    }
                    let v = self.expr(Ctx::Matrix)?;
                    if row.len() + v.data.len() > MAX_COLS {
                        return Err((t.line, format!("more than {MAX_COLS} columns in a row")));
                    }
                    if v.rows != 1 {
                        return Err((
                            t.line,
                            "a matrix inside a matrix row must be a row vector".into(),
                        ));
                    }
                    row.extend_from_slice(&v.data);
                }
            }
        }
        self.leave();
        let (c, _) = cols.unwrap_or((0, open));
        Ok((
            Mat {
                rows: lines.len(),
                cols: c,
                data,
            },
            lines,
        ))
    }

    fn expr(&mut self, ctx: Ctx) -> Result<Mat, Fail> {
        self.enter()?;
        let mut a = self.term(ctx)?;
        loop {
            let t = self.peek();
            let op = match t.tok {
                Tok::Op(op @ ("+" | "-")) => op,
                _ => break,
            };
            // `[1 -2]` is two elements; `[1 - 2]` and `[1-2]` are one.
            if ctx == Ctx::Matrix && t.space && !self.peek_at(1).space {
                break;
            }
            let line = t.line;
            self.next();
            let b = self.term(ctx)?;
            a = elementwise(a, b, op, line)?;
        }
        self.leave();
        Ok(a)
    }

    fn term(&mut self, ctx: Ctx) -> Result<Mat, Fail> {
        let mut a = self.unary(ctx)?;
        while let Tok::Op(op @ ("*" | "/" | ".*" | "./")) = self.peek().tok {
            let line = self.line();
            self.next();
            let b = self.unary(ctx)?;
            a = match op {
                "*" | "/" if !a.is_scalar() && !b.is_scalar() => {
                    return Err((
                        line,
                        format!(
                            "matrix {} ({}×{} {op} {}×{}) is not supported; only scalar \
                             and element-wise arithmetic",
                            if op == "*" { "product" } else { "division" },
                            a.rows,
                            a.cols,
                            b.rows,
                            b.cols
                        ),
                    ))
                }
                "/" if !b.is_scalar() => {
                    return Err((line, "division by a matrix is not supported".into()))
                }
                _ => elementwise(a, b, op, line)?,
            };
        }
        Ok(a)
    }

    fn unary(&mut self, ctx: Ctx) -> Result<Mat, Fail> {
        match self.peek().tok {
            Tok::Op("-") => {
                self.next();
                self.enter()?;
                let v = self.unary(ctx)?.map(|x| -x);
                self.leave();
                Ok(v)
            }
            Tok::Op("+") => {
                self.next();
                self.enter()?;
                let v = self.unary(ctx);
                self.leave();
                v
            }
            _ => self.power(ctx),
        }
    }

    fn power(&mut self, ctx: Ctx) -> Result<Mat, Fail> {
        let mut a = self.primary(ctx)?;
        while let Tok::Op(op @ ("^" | ".^")) = self.peek().tok {
            let line = self.line();
            self.next();
            // The exponent may carry its own sign (`10^-3`).
            let b = match self.peek().tok {
                Tok::Op("-") | Tok::Op("+") => {
                    self.enter()?;
                    let neg = self.next().tok == Tok::Op("-");
                    let v = self.primary(ctx)?;
                    self.leave();
                    if neg {
                        v.map(|x| -x)
                    } else {
                        v
                    }
                }
                _ => self.primary(ctx)?,
            };
            if op == "^" && !(a.is_scalar() && b.is_scalar()) {
                return Err((
                    line,
                    "matrix power (^) is not supported; use .^ for element-wise powers".into(),
                ));
            }
            a = elementwise(a, b, ".^", line)?;
        }
        Ok(a)
    }

    fn primary(&mut self, ctx: Ctx) -> Result<Mat, Fail> {
        let t = self.next();
        match t.tok {
            Tok::Num(v) => Ok(Mat::scalar(v)),
            Tok::LParen => {
                self.enter()?;
                let inner = if let Ctx::Index(n) = ctx {
                    Ctx::Index(n)
                } else {
                    Ctx::Plain
                };
                let v = self.expr(inner)?;
                self.expect(&Tok::RParen, "`)`")?;
                self.leave();
                Ok(v)
            }
            Tok::LBrack => {
                self.pos -= 1;
                Ok(self.matrix_literal()?.0)
            }
            Tok::Ident(name) => self.named(name, t.line, ctx),
            other => Err((
                t.line,
                format!("expected a number or a name, found {}", describe(&other)),
            )),
        }
    }

    fn named(&mut self, name: String, line: usize, ctx: Ctx) -> Result<Mat, Fail> {
        // In a matrix, `f (3)` is two elements: only `f(3)` is a call.
        let call = self.peek().tok == Tok::LParen && !(ctx == Ctx::Matrix && self.peek().space);
        match name.as_str() {
            "end" => match ctx {
                Ctx::Index(n) => Ok(Mat::scalar(n as f64)),
                _ => Err((line, "`end` outside an index".into())),
            },
            "mpc" => {
                self.expect(&Tok::Dot, "`.` after mpc")?;
                let field = self.ident("a field name after `mpc.`")?;
                let m = match self.fields.get(&field) {
                    Some(Value::Mat(m)) => m.clone(),
                    Some(Value::Str(_)) => {
                        return Err((line, format!("mpc.{field} is a string, not a number")))
                    }
                    None => return Err((line, format!("mpc.{field} is not defined yet"))),
                };
                let indexed =
                    self.peek().tok == Tok::LParen && !(ctx == Ctx::Matrix && self.peek().space);
                if !indexed {
                    return Ok(m);
                }
                let (ri, ci) = self.indices(&m, &field)?;
                let rows: Vec<usize> = match ri {
                    Index::All => (0..m.rows).collect(),
                    Index::List(v) => v,
                };
                let cols: Vec<usize> = match ci {
                    Index::All => (0..m.cols).collect(),
                    Index::List(v) => v,
                };
                let mut data = Vec::with_capacity(rows.len() * cols.len());
                for &r in &rows {
                    for &c in &cols {
                        data.push(m.data[r * m.cols + c]);
                    }
                }
                Ok(Mat {
                    rows: rows.len(),
                    cols: cols.len(),
                    data,
                })
            }
            "pi" if !call => Ok(Mat::scalar(std::f64::consts::PI)),
            "Inf" | "inf" if !call => Ok(Mat::scalar(f64::INFINITY)),
            "NaN" | "nan" if !call => Ok(Mat::scalar(f64::NAN)),
            _ => {
                if call {
                    let f = function(&name).ok_or_else(|| {
                        let what = if self.vars.contains_key(&name) {
                            format!("indexing the variable `{name}` is not supported")
                        } else {
                            format!(
                                "`{name}(…)` is not a function gridpoll evaluates (sqrt, abs, \
                                 exp, log, log10, sin, cos, tan, asin, acos, atan, round, floor, \
                                 ceil)"
                            )
                        };
                        (line, what)
                    })?;
                    self.next();
                    self.enter()?;
                    let arg = self.expr(Ctx::Plain)?;
                    self.leave();
                    if self.peek().tok == Tok::Comma {
                        return Err((line, format!("{name} takes one argument here")));
                    }
                    self.expect(&Tok::RParen, &format!("`)` closing {name}("))?;
                    return Ok(arg.map(f));
                }
                match self.vars.get(&name) {
                    Some(Value::Mat(m)) => Ok(m.clone()),
                    Some(Value::Str(_)) => {
                        Err((line, format!("`{name}` is a string, not a number")))
                    }
                    None => Err((line, format!("`{name}` is not defined"))),
                }
            }
        }
    }
}

fn elementwise(a: Mat, b: Mat, op: &str, line: usize) -> Result<Mat, Fail> {
    let f = |x: f64, y: f64| match op {
        "+" => x + y,
        "-" => x - y,
        "*" | ".*" => x * y,
        "/" | "./" => x / y,
        _ => x.powf(y),
    };
    if a.is_scalar() {
        let s = a.data[0];
        return Ok(b.map(|y| f(s, y)));
    }
    if b.is_scalar() {
        let s = b.data[0];
        return Ok(a.map(|x| f(x, s)));
    }
    if a.rows != b.rows || a.cols != b.cols {
        return Err((
            line,
            format!(
                "sizes do not agree: {}×{} {op} {}×{}",
                a.rows, a.cols, b.rows, b.cols
            ),
        ));
    }
    let data = a.data.iter().zip(&b.data).map(|(x, y)| f(*x, *y)).collect();
    Ok(Mat {
        rows: a.rows,
        cols: a.cols,
        data,
    })
}
