//! Rerun recorder (in progress).
