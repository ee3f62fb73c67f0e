//! gridpoll: sensor scheduling for voltage regulation (work in progress).

pub mod feeder;
pub mod record;
