//! Errors of the model crate: bad configs and inputs of the wrong shape.

/// Why a model could not be built, run or scored.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A config value is out of range.
    #[error("invalid config value `{key}`: {reason}")]
    Config {
        /// The dotted config key, e.g. `head.bins`.
        key: &'static str,
        /// What was expected.
        reason: String,
    },
    /// A tensor does not have the expected shape.
    #[error("wrong shape for {what}: expected {expected}, got {got:?}")]
    Shape {
        /// Which input.
        what: &'static str,
        /// The expected shape, in words.
        expected: String,
        /// The shape that was given.
        got: Vec<usize>,
    },
    /// The loss needs a head the model was built without.
    #[error("the full loss needs the {head} head, but the model was built without it")]
    MissingHead {
        /// The missing head.
        head: &'static str,
    },
    /// A clip length is zero or longer than the padded clip.
    #[error(
        "clip {index} of the batch has length {length}; expected 1..={padded} (the padded length)"
    )]
    Length {
        /// Index of the clip in the batch.
        index: usize,
        /// Its real length.
        length: usize,
        /// The padded length T of the batch.
        padded: usize,
    },
    /// The fast inference path does not cover this part of the model (run it with Burn).
    #[error("the fast inference path does not support {what}: {reason}")]
    Unsupported {
        /// The part of the model.
        what: &'static str,
        /// Why, and what is supported.
        reason: String,
    },
    /// An input the fast inference path cannot run (e.g. image sides the kernels do not take).
    #[error("cannot run {what} on the fast path: {reason}")]
    Input {
        /// Which input.
        what: &'static str,
        /// What was expected.
        reason: String,
    },
    /// Streamed states cannot be batched into one step (or one is of another engine's kind).
    #[error("cannot batch the streams' states: {reason}")]
    State {
        /// What differs.
        reason: String,
    },
    /// A weight could not be read from the Burn module or packed into a kernel.
    #[error("cannot build the fast network from {what}: {reason}")]
    FastWeights {
        /// The module path or kernel buffer.
        what: String,
        /// What went wrong.
        reason: String,
    },
}

/// Fails with [`ModelError::Shape`] unless `got == expected`.
pub(crate) fn check_shape(
    what: &'static str,
    got: &[usize],
    expected: &[Option<usize>],
    words: &str,
) -> Result<(), ModelError> {
    let ok = got.len() == expected.len()
        && got
            .iter()
            .zip(expected)
            .all(|(g, e)| e.is_none_or(|e| e == *g));
    if ok {
        Ok(())
    } else {
        Err(ModelError::Shape {
            what,
            expected: words.to_string(),
            got: got.to_vec(),
        })
    }
}
