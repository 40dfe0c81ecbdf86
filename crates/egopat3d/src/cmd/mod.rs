//! Subcommands, one module each.

pub mod common;
pub mod data;
pub mod demo;
pub mod eval;
pub mod hands;
pub mod landmarks;
pub mod model;
pub mod predict;
pub mod replay;
pub mod robot;
pub mod serve;
pub mod synth;
pub mod table;
pub mod test;
pub mod train;
pub mod weights;
