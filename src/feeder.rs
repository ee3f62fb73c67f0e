//! IEEE 33-bus feeder model (in progress).
