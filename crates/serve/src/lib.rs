//! `egopat3d serve`: camera clients stream frames over WebSocket (PROTOCOL.md at the repository
//! root), each client one stream of the batched online predictor, one JSON prediction back per
//! frame. A frame that arrives while its stream is busy replaces the waiting one (latency stays
//! bounded; drops are counted and reported), and a slow, malformed or vanishing client affects no
//! other. The stream that asks for it drives the robot through a channel of timestamped points;
//! this crate knows nothing of the robot.

#![warn(missing_docs)]

pub mod board;
pub mod client;
pub mod error;
pub mod mailbox;
pub mod options;
pub mod page;
pub mod protocol;
pub mod replay;
pub mod server;
pub mod stats;
pub mod view;
pub mod worker;

#[cfg(test)]
mod tests;
#[cfg(test)]
mod view_tests;

pub use error::ServeError;
pub use options::ServeOptions;
pub use protocol::{Drops, ServerMessage, encode_frame};
pub use server::{Running, STREAM_PATH, start};
pub use stats::{Report, StreamReport};
pub use view::{FrameView, RobotView, View, ViewOptions, ViewSender};
pub use worker::Published;
pub use worker::unix_ns;
