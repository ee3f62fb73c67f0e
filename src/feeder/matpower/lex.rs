//! Tokens of a MATPOWER case file: numbers, names, strings, operators and
//! brackets, with the line of each and whether whitespace precedes it (which
//! separates the elements of a matrix row). Comments (`%`, `%{ … %}`) and
//! continuations (`...`) are consumed here.

// ---------------------------------------------------------------------------
// Lexer
// ---------------------------------------------------------------------------

#[derive(Debug, Clone, PartialEq)]
pub(super) enum Tok {
    Num(f64),
    Ident(String),
    Str(String),
    /// `+ - * / ^ .* ./ .^`
    Op(&'static str),
    LParen,
    RParen,
    LBrack,
    RBrack,
    LBrace,
    RBrace,
    Comma,
    Semi,
    Newline,
    Assign,
    Colon,
    Dot,
    Eof,
}

#[derive(Debug, Clone)]
pub(super) struct Token {
    pub(super) tok: Tok,
    pub(super) line: usize,
    /// Whitespace (or a continuation) right before the token: inside
    /// brackets it separates elements (`[1 -2]` is two, `[1 - 2]` one).
    pub(super) space: bool,
    pub(super) start: usize,
    pub(super) end: usize,
}

pub(super) type Fail = (usize, String);

pub(super) fn lex(text: &str) -> Result<Vec<Token>, Fail> {
    let b = text.as_bytes();
    let mut out: Vec<Token> = Vec::new();
    let mut i = 0;
    let mut line = 1;
    let mut space = false;
    let mut at_line_start = true;
    while i < b.len() {
        let c = b[i];
        // Block comments: `%{` and `%}` alone on their lines.
        if at_line_start {
            let end = text[i..].find('\n').map_or(b.len(), |e| i + e);
            if text[i..end].trim() == "%{" {
                let open = line;
                let mut j = end;
                loop {
                    if j >= b.len() {
                        return Err((open, "block comment `%{` is never closed by `%}`".into()));
                    }
                    j += 1; // the newline
                    line += 1;
                    let e = text[j..].find('\n').map_or(b.len(), |e| j + e);
                    if text[j..e].trim() == "%}" {
                        i = e;
                        break;
                    }
                    j = e;
                }
                continue;
            }
        }
        at_line_start = false;
        let start = i;
        let push = |out: &mut Vec<Token>, tok: Tok, end: usize, space: &mut bool| {
            out.push(Token {
                tok,
                line,
                space: *space,
                start,
                end,
            });
            *space = false;
        };
        match c {
            b'\n' => {
                push(&mut out, Tok::Newline, i + 1, &mut space);
                line += 1;
                i += 1;
                at_line_start = true;
            }
            b' ' | b'\t' | b'\r' => {
                space = true;
                i += 1;
            }
            b'%' => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'.' if text[i..].starts_with("...") => {
                // Continuation: the rest of the line is a comment and the
                // statement goes on.
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
                if i < b.len() {
                    i += 1;
                    line += 1;
                }
                space = true;
            }
            b'0'..=b'9' => {
                let e = number_end(b, i);
                let s = &text[i..e];
                let v: f64 = s
                    .parse()
                    .map_err(|_| (line, format!("`{s}` is not a number")))?;
                push(&mut out, Tok::Num(v), e, &mut space);
                i = e;
            }
            b'.' if i + 1 < b.len() && b[i + 1].is_ascii_digit() => {
                let e = number_end(b, i);
                let s = &text[i..e];
                let v: f64 = s
                    .parse()
                    .map_err(|_| (line, format!("`{s}` is not a number")))?;
                push(&mut out, Tok::Num(v), e, &mut space);
                i = e;
            }
            b'a'..=b'z' | b'A'..=b'Z' | b'_' => {
                let mut e = i;
                while e < b.len() && (b[e].is_ascii_alphanumeric() || b[e] == b'_') {
                    e += 1;
                }
                push(&mut out, Tok::Ident(text[i..e].to_string()), e, &mut space);
                i = e;
            }
            b'\'' | b'"' => {
                let after_operand = !space
                    && out.last().is_some_and(|t| {
                        matches!(
                            t.tok,
                            Tok::Num(_) | Tok::Ident(_) | Tok::RParen | Tok::RBrack
                        )
                    });
                if c == b'\'' && after_operand {
                    return Err((
                        line,
                        "the transpose operator ' is not supported in a case file".into(),
                    ));
                }
                let mut e = i + 1;
                let mut s = String::new();
                loop {
                    if e >= b.len() || b[e] == b'\n' {
                        return Err((line, "string is not closed on its line".into()));
                    }
                    if b[e] == c {
                        if e + 1 < b.len() && b[e + 1] == c {
                            s.push(c as char);
                            e += 2;
                            continue;
                        }
                        break;
                    }
                    let ch = text[e..].chars().next().expect("inside the text");
                    s.push(ch);
                    e += ch.len_utf8();
                }
                push(&mut out, Tok::Str(s), e + 1, &mut space);
                i = e + 1;
            }
            b'.' => {
                let op = match b.get(i + 1) {
                    Some(b'*') => Some(".*"),
                    Some(b'/') => Some("./"),
                    Some(b'^') => Some(".^"),
                    Some(b'\'') => {
                        return Err((line, "the transpose operator .' is not supported".into()))
                    }
                    _ => None,
                };
                match op {
                    Some(op) => {
                        push(&mut out, Tok::Op(op), i + 2, &mut space);
                        i += 2;
                    }
                    None => {
                        push(&mut out, Tok::Dot, i + 1, &mut space);
                        i += 1;
                    }
                }
            }
            b'+' | b'-' | b'*' | b'/' | b'^' => {
                let op = match c {
                    b'+' => "+",
                    b'-' => "-",
                    b'*' => "*",
                    b'/' => "/",
                    _ => "^",
                };
                push(&mut out, Tok::Op(op), i + 1, &mut space);
                i += 1;
            }
            b'=' if b.get(i + 1) == Some(&b'=') => {
                return Err((
                    line,
                    "comparisons (==) are not supported in a case file".into(),
                ))
            }
            b'=' => {
                push(&mut out, Tok::Assign, i + 1, &mut space);
                i += 1;
            }
            b'(' | b')' | b'[' | b']' | b'{' | b'}' | b',' | b';' | b':' => {
                let tok = match c {
                    b'(' => Tok::LParen,
                    b')' => Tok::RParen,
                    b'[' => Tok::LBrack,
                    b']' => Tok::RBrack,
                    b'{' => Tok::LBrace,
                    b'}' => Tok::RBrace,
                    b',' => Tok::Comma,
                    b';' => Tok::Semi,
                    _ => Tok::Colon,
                };
                push(&mut out, tok, i + 1, &mut space);
                i += 1;
            }
            _ => {
                let ch = text[i..].chars().next().expect("inside the text");
                let what = match ch {
                    '<' | '>' | '~' | '&' | '|' => {
                        "comparisons and logical operators are not supported".to_string()
                    }
                    '\\' => "left division (\\) is not supported".to_string(),
                    _ => format!("unexpected character {:?}", ch),
                };
                return Err((line, format!("{what} in a case file")));
            }
        }
    }
    out.push(Token {
        tok: Tok::Eof,
        line,
        space,
        start: b.len(),
        end: b.len(),
    });
    Ok(out)
}

/// End of a number literal starting at `i`: digits, one `.` (unless it
/// starts an element-wise operator), digits, exponent.
fn number_end(b: &[u8], mut i: usize) -> usize {
    while i < b.len() && b[i].is_ascii_digit() {
        i += 1;
    }
    if i < b.len()
        && b[i] == b'.'
        && !matches!(b.get(i + 1), Some(b'*' | b'/' | b'^' | b'\''))
        && !(b.get(i + 1) == Some(&b'.') && b.get(i + 2) == Some(&b'.'))
    {
        i += 1;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
    }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        let mut j = i + 1;
        if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
            j += 1;
        }
        if j < b.len() && b[j].is_ascii_digit() {
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
            i = j;
        }
    }
    i
}

pub(super) fn describe(t: &Tok) -> String {
    match t {
        Tok::Num(v) => format!("the number {v}"),
        Tok::Ident(s) => format!("`{s}`"),
        Tok::Str(s) => format!("the string '{s}'"),
        Tok::Op(o) => format!("`{o}`"),
        Tok::LParen => "`(`".into(),
        Tok::RParen => "`)`".into(),
        Tok::LBrack => "`[`".into(),
        Tok::RBrack => "`]`".into(),
        Tok::LBrace => "`{`".into(),
        Tok::RBrace => "`}`".into(),
        Tok::Comma => "`,`".into(),
        Tok::Semi => "`;`".into(),
        Tok::Newline => "the end of the line".into(),
        Tok::Assign => "`=`".into(),
        Tok::Colon => "`:`".into(),
        Tok::Dot => "`.`".into(),
        Tok::Eof => "the end of the file".into(),
    }
}
