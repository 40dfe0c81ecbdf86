//! The robot crate's tests: kinematics, simulator, wire formats, fake controller, behaviours.

mod kinematics;
