//! UR's Real-Time Data Exchange (RTDE, port 30004): the wire codec, the documented variables,
//! a client, and the controller's side for the fake.

pub mod client;
pub mod codec;
pub mod server;
pub mod vars;
