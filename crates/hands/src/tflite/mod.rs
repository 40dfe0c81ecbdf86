//! Reading MediaPipe's .tflite files and the load-time edits that make them run under tract-tflite.

mod edit;
mod graph;
mod write;

pub use graph::ReadError;

/// Reads a float TFLite model, applies the three graph edits and returns the edited flatbuffer.
pub fn prepare(bytes: &[u8]) -> Result<Vec<u8>, ReadError> {
    let mut g = graph::Graph::read(bytes)?;
    edit::fold_dequantize(&mut g)?;
    edit::rewrite_unsupported(&mut g)?;
    edit::check_finite(&g)?;
    Ok(write::write(&g))
}
