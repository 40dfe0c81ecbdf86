//! Workflows that wire several stages together: the demo, Table I runs, the streamed strip and
//! the robot demo.

pub mod demo;
pub mod hri;
pub mod strip;
pub mod table;
