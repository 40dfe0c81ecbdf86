//! Workflows that wire several stages together: the demo, Table I runs and the streamed strip.

pub mod demo;
pub mod strip;
pub mod table;
