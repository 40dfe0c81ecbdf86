//! Subcommands, one module each.

pub mod common;
pub mod data;
pub mod demo;
pub mod eval;
pub mod model;
pub mod synth;
