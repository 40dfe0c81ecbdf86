//! Errors of kernel construction (wrong weight sizes or geometry) and of a network's input.

/// A kernel could not be built from the weights it was given.
#[derive(Debug, thiserror::Error)]
pub enum KernelError {
    /// A weight buffer has the wrong number of elements.
    #[error("{what}: {got} values, expected {expected} ({shape})")]
    WeightSize {
        /// Which buffer (e.g. "stages.2.4.pwconv1.weight").
        what: String,
        /// Values given.
        got: usize,
        /// Values expected.
        expected: usize,
        /// The expected shape, in words.
        shape: String,
    },
    /// A weight is NaN or infinite.
    #[error("{what}: non-finite value at index {index}")]
    NonFinite {
        /// Which buffer.
        what: String,
        /// Index of the first bad value.
        index: usize,
    },
    /// Kernel sizes, strides or layer widths that do not fit together.
    #[error("{what}: {detail}")]
    Geometry {
        /// Which layer.
        what: String,
        /// What is wrong, in words.
        detail: String,
    },
    /// A network's input does not have the shape it needs.
    #[error("{what}: {detail}")]
    InputShape {
        /// Which input.
        what: String,
        /// What was given and what was expected, in words.
        detail: String,
    },
}

/// Checks that `values` holds `expected` finite values.
pub fn check_weights(
    what: &str,
    values: &[f32],
    expected: usize,
    shape: &str,
) -> Result<(), KernelError> {
    if values.len() != expected {
        return Err(KernelError::WeightSize {
            what: what.to_string(),
            got: values.len(),
            expected,
            shape: shape.to_string(),
        });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(KernelError::NonFinite {
            what: what.to_string(),
            index,
        }),
        None => Ok(()),
    }
}
