//! placeholder-free lib, filled below

pub mod nets;
