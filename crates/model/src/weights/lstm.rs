//! PyTorch's packed `nn.LSTM` weights (`weight_ih_l{k}` = [W_i; W_f; W_g; W_o] stacked on rows)
//! and our per-gate Linears (`layers.{k}.{input,forget,cell,output}_gate.{input,hidden}_transform`).

use std::collections::BTreeMap;

use burn::store::burn_pack::{Bytes, Tensor as PackTensor};
use regex::Regex;

/// Our gate fields in torch's row-block order i, f, g, o.
pub const GATES: [&str; 4] = ["input_gate", "forget_gate", "cell_gate", "output_gate"];

/// Where the temporal model lives in both state dicts.
const PREFIX: &str = "temporalnet.";

/// One packed torch key: `weight`/`bias`, `ih`/`hh`, layer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packed {
    /// `weight` or `bias`.
    pub leaf: String,
    /// `ih` (input) or `hh` (hidden).
    pub side: String,
    /// Layer index.
    pub layer: usize,
}

impl Packed {
    /// Parses `temporalnet.{weight,bias}_{ih,hh}_l{k}`.
    pub fn parse(key: &str) -> Option<Self> {
        let re = Regex::new(r"^temporalnet\.(weight|bias)_(ih|hh)_l(\d+)$").ok()?;
        let caps = re.captures(key)?;
        Some(Self {
            leaf: caps[1].to_string(),
            side: caps[2].to_string(),
            layer: caps[3].parse().ok()?,
        })
    }

    /// The torch key.
    pub fn key(&self) -> String {
        format!("{PREFIX}{}_{}_l{}", self.leaf, self.side, self.layer)
    }

    /// Our key of one gate's part.
    pub fn gate_key(&self, gate: &str) -> String {
        let transform = if self.side == "ih" { "input" } else { "hidden" };
        format!(
            "{PREFIX}layers.{}.{gate}.{transform}_transform.{}",
            self.layer, self.leaf
        )
    }
}

/// Splits a packed tensor ([4H, ..] rows) into the four gate tensors named ours, in GATES order.
pub fn split(packed: &Packed, tensor: &PackTensor) -> Result<Vec<PackTensor>, String> {
    let rows = tensor.shape.first().copied().unwrap_or(0);
    if rows == 0 || !rows.is_multiple_of(GATES.len()) || tensor.shape.len() > 2 {
        return Err(format!(
            "expected a packed LSTM tensor [4H] or [4H, in], found {:?}",
            tensor.shape
        ));
    }
    let bytes = tensor.to_bytes().map_err(|e| e.to_string())?;
    let chunk = bytes.len() / GATES.len();
    let mut shape = tensor.shape.to_vec();
    shape[0] = rows / GATES.len();
    Ok(GATES
        .iter()
        .zip(bytes.chunks_exact(chunk))
        .map(|(gate, part)| {
            PackTensor::new(
                packed.gate_key(gate),
                tensor.dtype,
                shape.clone(),
                None,
                Bytes::from_bytes_vec(part.to_vec()),
            )
        })
        .collect())
}

/// Replaces our per-gate tensors (torch layout) in `tensors` by torch's packed ones.
pub fn pack(tensors: &mut BTreeMap<String, PackTensor>) -> Result<(), String> {
    let mut layer = 0;
    while tensors.contains_key(&format!(
        "{PREFIX}layers.{layer}.input_gate.input_transform.weight"
    )) {
        for (leaf, side) in [
            ("weight", "ih"),
            ("weight", "hh"),
            ("bias", "ih"),
            ("bias", "hh"),
        ] {
            let packed = Packed {
                leaf: leaf.into(),
                side: side.into(),
                layer,
            };
            let mut bytes = Vec::new();
            let mut first: Option<PackTensor> = None;
            for gate in GATES {
                let key = packed.gate_key(gate);
                let part = tensors
                    .remove(&key)
                    .ok_or_else(|| format!("LSTM gate tensor {key} is missing"))?;
                bytes.extend_from_slice(&part.to_bytes().map_err(|e| e.to_string())?);
                first.get_or_insert(part);
            }
            let first = first.ok_or("no LSTM gates")?;
            let mut shape = first.shape.to_vec();
            shape[0] *= GATES.len();
            let key = packed.key();
            tensors.insert(
                key.clone(),
                PackTensor::new(key, first.dtype, shape, None, Bytes::from_bytes_vec(bytes)),
            );
        }
        layer += 1;
    }
    Ok(())
}
