//! One TFLite model run by tract (after the load-time graph edits), single-threaded.

use std::path::{Path, PathBuf};

use tract_tflite::prelude::*;

use crate::error::HandsError;
use crate::tflite;

/// A loaded model with a fixed NHWC float input and float outputs of known sizes.
pub struct Network {
    path: PathBuf,
    input_shape: [usize; 4],
    state: TypedSimpleState,
}

impl Network {
    /// Loads `path`, checks it takes `input_shape` and gives outputs of `output_lens` elements
    /// (else [`HandsError::WrongModel`] naming `kind`), and optimizes it.
    pub fn load(
        path: &Path,
        kind: &'static str,
        input_shape: [usize; 4],
        output_lens: &[usize],
    ) -> Result<Network, HandsError> {
        let bytes = std::fs::read(path).map_err(|error| HandsError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        let bad = |reason: String| HandsError::BadModel {
            path: path.to_path_buf(),
            reason,
        };
        let edited = tflite::prepare(&bytes).map_err(bad)?;
        let model = tract_tflite::tflite()
            .model_for_read(&mut edited.as_slice())
            .map_err(|e| bad(format!("{e:#}")))?;
        let wrong = |reason: String| HandsError::WrongModel {
            path: path.to_path_buf(),
            expected: kind,
            reason,
        };
        let inputs = model.input_outlets().map_err(|e| bad(format!("{e:#}")))?;
        let input_fact = match inputs {
            [one] => model.outlet_fact(*one).map_err(|e| bad(format!("{e:#}")))?,
            _ => return Err(wrong(format!("{} inputs, expected 1", inputs.len()))),
        };
        let shape = input_fact.shape.as_concrete().map(|s| s.to_vec());
        if shape.as_deref() != Some(&input_shape[..]) || input_fact.datum_type != f32::datum_type()
        {
            return Err(wrong(format!(
                "input {input_fact:?}, expected f32 {input_shape:?}"
            )));
        }
        let outputs = model.output_outlets().map_err(|e| bad(format!("{e:#}")))?;
        let lens: Vec<Option<usize>> = outputs
            .iter()
            .map(|o| {
                model
                    .outlet_fact(*o)
                    .ok()
                    .and_then(|f| f.shape.as_concrete().map(|s| s.iter().product()))
            })
            .collect();
        if lens != output_lens.iter().map(|&l| Some(l)).collect::<Vec<_>>() {
            return Err(wrong(format!(
                "output sizes {lens:?}, expected {output_lens:?}"
            )));
        }
        let plan = model
            .into_optimized()
            .and_then(|m| m.into_runnable())
            .map_err(|e| bad(format!("{e:#}")))?;
        let state = plan.spawn().map_err(|e| bad(format!("{e:#}")))?;
        Ok(Network {
            path: path.to_path_buf(),
            input_shape,
            state,
        })
    }

    /// Runs the model on one NHWC input; returns each output flattened. Non-finite outputs are an error.
    pub fn run(&mut self, input: Vec<f32>) -> Result<Vec<Vec<f32>>, HandsError> {
        let fail = |reason: String| HandsError::Inference {
            path: self.path.clone(),
            reason,
        };
        let tensor =
            Tensor::from_shape(&self.input_shape, &input).map_err(|e| fail(format!("{e:#}")))?;
        let outputs = self
            .state
            .run(tvec!(tensor.into()))
            .map_err(|e| fail(format!("{e:#}")))?;
        let mut flat = Vec::with_capacity(outputs.len());
        for (i, o) in outputs.iter().enumerate() {
            let view = o.try_as_plain_ram().map_err(|e| fail(format!("{e:#}")))?;
            let values = view
                .as_slice::<f32>()
                .map_err(|e| fail(format!("{e:#}")))?
                .to_vec();
            if values.iter().any(|v| !v.is_finite()) {
                return Err(HandsError::NonFinite {
                    path: self.path.clone(),
                    output: i,
                });
            }
            flat.push(values);
        }
        Ok(flat)
    }
}
