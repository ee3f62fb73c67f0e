//! Small helpers that several stages share and that belong to none of them:
//! one-line messages and counts for users ([`text`]), the few vector kernels
//! of the hot loops ([`linalg`]), and Ctrl-C as a request to stop
//! ([`interrupt`]). Nothing here imports any other part of gridpoll.

pub mod interrupt;
pub mod linalg;
pub mod text;
