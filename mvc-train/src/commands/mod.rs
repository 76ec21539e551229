//! The `mvc` subcommands, one module each: the arguments (clap) and the function that runs them.

pub mod consistency;
pub mod data;
pub mod demo;
pub mod eval;
pub mod export;
pub mod import;
pub mod infer;
pub mod selftest;
pub mod table1;
pub mod train;
