//! The robot crate's tests: kinematics, simulator, wire formats, fake controller, behaviours,
//! the HRI harness.

mod kinematics;
mod rtde;
mod script;
mod sim;
