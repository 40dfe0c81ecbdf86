//! Our network out to safetensors under the authors' `Baseline_RGB` keys, so that PyTorch's
//! `load_state_dict` (strict) takes it: Linear weights back to [out, in], norm `gamma`/`beta` as
//! `weight`/`bias`, LSTM gates re-packed, and a `num_batches_tracked` per BatchNorm.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use burn::store::burn_pack::{Bytes, Tensor as PackTensor};
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot};
use burn::tensor::DType;
use safetensors::Dtype;
use safetensors::tensor::TensorView;

use super::WeightsError;
use super::lstm;
use super::names::OursToAuthors;
use crate::backbone::BackboneName;
use crate::model::Egopat3dNet;

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportSummary {
    /// The file.
    pub path: PathBuf,
    /// Tensors written.
    pub tensors: usize,
    /// Bytes of tensor data.
    pub bytes: usize,
}

/// The network's state dict under the authors' keys, in PyTorch layout.
pub fn authors_state_dict(
    net: &Egopat3dNet,
    backbone: BackboneName,
) -> Result<BTreeMap<String, PackTensor>, String> {
    let mut tensors: BTreeMap<String, PackTensor> = net
        .collect(None, Some(Box::new(BurnToPyTorchAdapter)), true)
        .into_iter()
        .map(|t| (t.name.clone(), t))
        .collect();
    lstm::pack(&mut tensors)?;
    let rules = OursToAuthors::new(backbone);
    let mut out = BTreeMap::new();
    for (key, mut tensor) in tensors {
        let theirs = rules.map(&key);
        if let Some(norm) = theirs.strip_suffix(".running_var") {
            let counter = format!("{norm}.num_batches_tracked");
            let zero = Bytes::from_bytes_vec(0i64.to_le_bytes().to_vec());
            out.insert(
                counter.clone(),
                PackTensor::new(counter, DType::I64, Vec::<usize>::new(), None, zero),
            );
        }
        tensor.name = theirs.clone();
        out.insert(theirs, tensor);
    }
    Ok(out)
}

/// Writes the network to `path` (safetensors, metadata `format = pt`), atomically.
pub fn export_safetensors(
    net: &Egopat3dNet,
    backbone: BackboneName,
    path: &Path,
) -> Result<ExportSummary, WeightsError> {
    let write_error = |reason: String| WeightsError::Write {
        path: path.to_path_buf(),
        reason,
    };
    let tensors = authors_state_dict(net, backbone).map_err(write_error)?;
    write_safetensors(&tensors, path)
}

/// Writes tensors to a safetensors file through a temporary file in the same folder.
pub fn write_safetensors(
    tensors: &BTreeMap<String, PackTensor>,
    path: &Path,
) -> Result<ExportSummary, WeightsError> {
    let write_error = |reason: String| WeightsError::Write {
        path: path.to_path_buf(),
        reason,
    };
    let mut data = Vec::with_capacity(tensors.len());
    for (key, tensor) in tensors {
        let bytes = tensor
            .to_bytes()
            .map_err(|e| write_error(format!("{key}: {e}")))?;
        let dtype = safetensors_dtype(tensor.dtype)
            .ok_or_else(|| write_error(format!("{key}: dtype {:?} unsupported", tensor.dtype)))?;
        data.push((key.clone(), dtype, tensor.shape.to_vec(), bytes));
    }
    let views = data
        .iter()
        .map(|(key, dtype, shape, bytes)| {
            TensorView::new(*dtype, shape.clone(), bytes)
                .map(|view| (key.clone(), view))
                .map_err(|e| write_error(format!("{key}: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let metadata = HashMap::from([("format".to_string(), "pt".to_string())]);
    egopat3d_data::atomic::write_at(path, |tmp| {
        safetensors::serialize_to_file(views, Some(metadata), tmp)
    })
    .map_err(|e| write_error(e.to_string()))?;
    Ok(ExportSummary {
        path: path.to_path_buf(),
        tensors: data.len(),
        bytes: data.iter().map(|(_, _, _, b)| b.len()).sum(),
    })
}

fn safetensors_dtype(dtype: DType) -> Option<Dtype> {
    Some(match dtype {
        DType::F64 => Dtype::F64,
        DType::F32 => Dtype::F32,
        DType::F16 => Dtype::F16,
        DType::BF16 => Dtype::BF16,
        DType::I64 => Dtype::I64,
        DType::I32 => Dtype::I32,
        DType::I16 => Dtype::I16,
        DType::I8 => Dtype::I8,
        DType::U64 => Dtype::U64,
        DType::U32 => Dtype::U32,
        DType::U16 => Dtype::U16,
        DType::U8 => Dtype::U8,
        DType::Bool(_) => Dtype::BOOL,
        _ => return None,
    })
}
