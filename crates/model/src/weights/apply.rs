//! Applying mapped tensors to a module, and the report of what did not fit.

use std::collections::HashMap;
use std::fmt;
use std::path::Path;

use burn::store::burn_pack::Tensor as PackTensor;
use burn::store::{ApplyError, ModuleSnapshot, PyTorchToBurnAdapter};

use super::WeightsError;

/// A tensor from a file under the name our module gives it (PyTorch layout still).
pub struct Mapped {
    /// The key as stored in the file (plus a note for split LSTM gates).
    pub source: String,
    /// The tensor, named by our module path.
    pub tensor: PackTensor,
}

/// Keys that do not fit: each list sorted, named both ways where known.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Mismatch {
    /// Parameters of the module that the file does not provide (our names).
    pub missing: Vec<String>,
    /// Keys of the file the module has no place for (file names).
    pub unexpected: Vec<String>,
    /// Keys present on both sides whose shapes differ: `file key -> ours: expected .., found ..`.
    pub misshaped: Vec<String>,
}

impl Mismatch {
    /// Whether everything fit.
    pub fn is_empty(&self) -> bool {
        self.missing.is_empty() && self.unexpected.is_empty() && self.misshaped.is_empty()
    }
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (title, keys) in [
            ("missing (in the module, not in the file)", &self.missing),
            (
                "unexpected (in the file, not in the module)",
                &self.unexpected,
            ),
            ("mis-shaped", &self.misshaped),
        ] {
            if keys.is_empty() {
                continue;
            }
            writeln!(f, "  {title}: {}", keys.len())?;
            for key in keys {
                writeln!(f, "    {key}")?;
            }
        }
        Ok(())
    }
}

/// Applies `tensors` to `module` with PyTorch-to-Burn adaptation; fails listing every key that
/// does not fit. `may_be_missing` names module parameters the file need not provide.
pub fn apply_mapped<M: ModuleSnapshot>(
    mut module: M,
    tensors: Vec<Mapped>,
    path: &Path,
    what: &str,
    may_be_missing: impl Fn(&str) -> bool,
) -> Result<M, WeightsError> {
    let source: HashMap<String, String> = tensors
        .iter()
        .map(|m| (m.tensor.name.clone(), m.source.clone()))
        .collect();
    let named = |ours: &str| match source.get(ours) {
        Some(file) if file != ours => format!("{file} (ours: {ours})"),
        _ => ours.to_string(),
    };
    let result = module.apply(
        tensors.into_iter().map(|m| m.tensor).collect(),
        None,
        Some(Box::new(PyTorchToBurnAdapter)),
        true,
    );
    let mut mismatch = Mismatch {
        missing: result
            .missing
            .iter()
            .map(|(path, _)| path.clone())
            .filter(|path| !may_be_missing(path))
            .collect(),
        unexpected: result.unused.iter().map(|k| named(k)).collect(),
        misshaped: Vec::new(),
    };
    for error in &result.errors {
        match error {
            ApplyError::ShapeMismatch {
                path,
                expected,
                found,
            } => mismatch.misshaped.push(format!(
                "{}: expected {expected:?}, found {found:?}",
                named(path)
            )),
            other => mismatch.misshaped.push(other.to_string()),
        }
    }
    mismatch.missing.sort();
    mismatch.unexpected.sort();
    mismatch.misshaped.sort();
    if mismatch.is_empty() {
        Ok(module)
    } else {
        Err(WeightsError::Mismatch {
            path: path.to_path_buf(),
            what: what.to_string(),
            mismatch,
        })
    }
}
