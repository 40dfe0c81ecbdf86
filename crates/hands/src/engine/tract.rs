//! The tract engine: tract-tflite 0.23.9 on the graph after the load-time edits, one thread.

use tract_tflite::prelude::*;

use crate::tflite::{self, Graph};

/// A graph optimized and ready to run under tract.
pub struct TractModel {
    input_shape: Vec<usize>,
    state: TypedSimpleState,
}

impl TractModel {
    /// Edits `g` for tract (PRELU, MEAN), loads and optimizes it.
    pub fn new(g: Graph, input_shape: &[usize]) -> Result<TractModel, String> {
        let edited = tflite::prepare_for_tract(g)?;
        let model = tract_tflite::tflite()
            .model_for_read(&mut edited.as_slice())
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| format!("{e:#}"))?;
        let state = model.spawn().map_err(|e| format!("{e:#}"))?;
        Ok(TractModel {
            input_shape: input_shape.to_vec(),
            state,
        })
    }

    /// Runs on one input of the model's input shape; returns each output flattened.
    pub fn run(&mut self, input: &[f32]) -> Result<Vec<Vec<f32>>, String> {
        let tensor = Tensor::from_shape(&self.input_shape, input).map_err(|e| format!("{e:#}"))?;
        let outputs = self
            .state
            .run(tvec!(tensor.into()))
            .map_err(|e| format!("{e:#}"))?;
        outputs
            .iter()
            .map(|o| {
                let view = o.try_as_plain_ram().map_err(|e| format!("{e:#}"))?;
                Ok(view
                    .as_slice::<f32>()
                    .map_err(|e| format!("{e:#}"))?
                    .to_vec())
            })
            .collect()
    }
}
