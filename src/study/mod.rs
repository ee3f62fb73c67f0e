//! Studies composed of experiments: the scaling study of every scheduler on
//! one problem ([`scaling`]), the reproduction study of the seed paper
//! ([`reproduce`]), and parameter sweeps with shards, journal and merge
//! ([`sweep`]).

pub mod reproduce;
pub mod scaling;
pub mod sweep;
