//! The robot crate's tests: kinematics, simulator, wire formats, fake controller, behaviours,
//! the HRI harness.

mod behaviours;
mod calibration;
mod fake;
mod hri;
mod kinematics;
mod peer;
mod rtde;
mod script;
mod sim;
