//! The robot side of EgoPAT3Dv2: a UR e-Series arm acting on the predicted action target.
//! UR kinematics, a 500 Hz controller simulator, the controller's wire interfaces (RTDE,
//! URScript, Dashboard) and a fake controller speaking them on loopback, the avoid and reach
//! behaviours with their guards and watchdog, and the HRI evaluation of both settings.
//! A leaf crate: it takes timestamped 3D points with a confidence and knows nothing of the model.

#![warn(missing_docs)]

pub mod behaviour;
pub mod calibration;
pub mod commands;
pub mod fake;
pub mod guards;
pub mod hri;
pub mod kinematics;
pub mod limits;
pub mod picture;
pub mod pose;
pub mod rtde;
pub mod script;
pub mod separation;
pub mod sim;
pub mod wire;
