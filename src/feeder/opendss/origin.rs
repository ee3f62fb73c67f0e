//! Where a script said something: the file and line every element, error
//! and skipped command carries (its own file, so the element classes and
//! the circuit that holds them both take it without importing each other).

/// Where something was written: the file as the caller named it (or as a
/// `Redirect` resolved it) and the 1-based line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Origin {
    pub file: String,
    pub line: usize,
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.file, self.line)
    }
}
