//! Reading a checkpoint's tensors by state-dict key, through burn-store's readers.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::store::burn_pack::Tensor as PackTensor;
use burn::store::{ModuleStore, PytorchStore, SafetensorsStore};

use super::WeightsError;

/// The tensors of one file, keyed as the file names them (nested dicts joined with `.`).
#[derive(Clone)]
pub struct StateDict {
    /// The file they came from.
    pub path: PathBuf,
    /// Key -> tensor (bytes are read on demand).
    pub tensors: BTreeMap<String, PackTensor>,
}

/// The checkpoint formats we read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    /// `torch.save` output (zip + pickle, or the legacy pickle format).
    Pytorch,
    /// Hugging Face safetensors.
    Safetensors,
}

fn format_of(path: &Path) -> Result<Format, WeightsError> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("pth" | "pt" | "bin" | "ckpt" | "tar") => Ok(Format::Pytorch),
        Some("safetensors") => Ok(Format::Safetensors),
        _ => Err(WeightsError::Format {
            path: path.to_path_buf(),
        }),
    }
}

/// Reads every tensor of a `.pth`/`.pt`/`.bin` (torch.save) or `.safetensors` file.
///
/// Keys are kept exactly as stored: a training checkpoint `{epoch, model_state_dict, ...}`
/// yields `model_state_dict.<key>` and `optimizer_state_dict.state.<i>.<name>` keys.
pub fn read_state_dict(path: &Path) -> Result<StateDict, WeightsError> {
    let read_error = |reason: String| WeightsError::Read {
        path: path.to_path_buf(),
        reason,
    };
    if !path.is_file() {
        return Err(read_error("no such file".into()));
    }
    let tensors = match format_of(path)? {
        Format::Pytorch => {
            let mut store = PytorchStore::from_file(path).map_indices_contiguous(false);
            store
                .get_all_tensors()
                .map_err(|e| read_error(e.to_string()))?
                .clone()
        }
        Format::Safetensors => {
            let mut store = SafetensorsStore::from_file(path).map_indices_contiguous(false);
            store
                .get_all_tensors()
                .map_err(|e| read_error(e.to_string()))?
                .clone()
        }
    };
    Ok(StateDict {
        path: path.to_path_buf(),
        tensors,
    })
}

impl StateDict {
    /// The model's own tensors: the `model_state_dict` entry of a training checkpoint when there
    /// is one (else everything), with the `module.` (DDP) and `_orig_mod.` (torch.compile)
    /// prefixes removed. Returns (key as in the file, key without wrappers, tensor).
    pub fn model_tensors(&self) -> Vec<(String, String, PackTensor)> {
        const NESTED: &str = "model_state_dict.";
        let nested = self.tensors.keys().any(|k| k.starts_with(NESTED));
        self.tensors
            .iter()
            .filter_map(|(key, tensor)| {
                let inner = if nested {
                    key.strip_prefix(NESTED)?
                } else {
                    key.as_str()
                };
                Some((
                    key.clone(),
                    strip_wrappers(inner).to_string(),
                    tensor.clone(),
                ))
            })
            .collect()
    }
}

/// Removes any run of `module.` and `_orig_mod.` prefixes.
pub fn strip_wrappers(mut key: &str) -> &str {
    loop {
        match key
            .strip_prefix("module.")
            .or_else(|| key.strip_prefix("_orig_mod."))
        {
            Some(rest) => key = rest,
            None => return key,
        }
    }
}
