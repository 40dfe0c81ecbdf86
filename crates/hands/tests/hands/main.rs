//! The hands crate's integration tests, one binary: the MediaPipe parity, the engines, the
//! full pass and bad input.

mod common;

mod bad_input;
mod engines;
mod parity;
mod pass;
