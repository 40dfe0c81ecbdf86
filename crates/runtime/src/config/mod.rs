//! Experiment configuration: one TOML file per experiment, a preset per Table I row, `--set` overrides.

mod experiment;
mod layered;
pub mod presets;
mod resolve;
mod validate;

pub use experiment::*;
pub use layered::{ConfigSources, apply_set, resolve_table};
pub use resolve::{SAVED_CONFIG, from_table, resolve};

/// Why a config could not be built; every variant names where the bad value came from.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A config file could not be read or written.
    #[error("cannot read config file {file}: {source}")]
    Read {
        /// The file.
        file: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A layer is not valid TOML.
    #[error("{origin}: {message}")]
    Parse {
        /// Which layer (file, preset or overlay).
        origin: String,
        /// What the parser said.
        message: String,
    },
    /// No shipped preset has this name.
    #[error("unknown preset `{name}`; known presets: {known}")]
    UnknownPreset {
        /// The name given.
        name: String,
        /// The shipped names.
        known: String,
    },
    /// No shipped overlay has this name.
    #[error("unknown overlay `{name}`; known overlays: {known}")]
    UnknownOverlay {
        /// The name given.
        name: String,
        /// The shipped names.
        known: String,
    },
    /// A `--set` is malformed.
    #[error("bad override `--set {set}`: {message}")]
    BadSet {
        /// The override as given.
        set: String,
        /// What is wrong.
        message: String,
    },
    /// A key is unknown, missing or of the wrong type.
    #[error("config key `{key}`: {message}")]
    UnknownKey {
        /// Dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value is out of range.
    #[error("config key `{key}`: {message}")]
    Invalid {
        /// Dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
}

#[cfg(test)]
mod table_rows;
