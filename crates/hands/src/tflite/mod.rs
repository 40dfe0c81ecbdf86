//! Reading MediaPipe's .tflite files into plain Rust values (with their float16 weights folded to
//! float32), and the load-time edits that make them run under tract-tflite.

mod edit;
mod graph;
mod write;

pub use graph::{Graph, OpDef, Options, ReadError};
#[cfg(test)]
pub use write::write;

/// Reads a float TFLite model's main subgraph with every float16 DEQUANTIZE folded into a float32
/// constant; fails on non-finite weights.
pub fn read_float(bytes: &[u8]) -> Result<Graph, ReadError> {
    let mut g = Graph::read(bytes)?;
    edit::fold_dequantize(&mut g)?;
    edit::check_finite(&g)?;
    Ok(g)
}

/// Rewrites the operators tract-tflite runs wrongly or not at all (PRELU, MEAN) and returns the
/// edited flatbuffer.
pub fn prepare_for_tract(mut g: Graph) -> Result<Vec<u8>, ReadError> {
    edit::rewrite_unsupported(&mut g)?;
    Ok(write::write(&g))
}
