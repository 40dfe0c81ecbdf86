//! Errors of the server itself (a client's bad message is a [`crate::protocol::BadMessage`],
//! sent to that client, never one of these).

use std::net::SocketAddr;

/// Why the server could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// A setting that cannot work.
    #[error("{flag}: {message}")]
    Options {
        /// The flag (or option) at fault.
        flag: String,
        /// What is wrong.
        message: String,
    },
    /// The address could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The predictor could not be built (on the worker thread).
    #[error("the predictor: {0}")]
    Predictor(String),
    /// The async runtime or a server thread failed.
    #[error("the server's runtime: {0}")]
    Runtime(String),
}
