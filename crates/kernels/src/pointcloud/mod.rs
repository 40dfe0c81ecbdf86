//! Point-cloud geometry for PointConv's set abstraction: farthest point sampling, k nearest
//! neighbours and the Gaussian kernel density, over `[N, 3]` row-major coordinates.
//!
//! These depend on the input coordinates only (no learned weights, no gradient), so the model
//! computes them here once per frame and hands the indices and densities to Burn.

mod density;
mod fps;
mod knn;

pub use density::inverse_density;
pub use fps::farthest_point_sample;
pub use knn::nearest_neighbours;

use crate::KernelError;

/// Checks that `xyz` holds whole `[x, y, z]` rows and returns their count.
fn points(what: &str, xyz: &[f32]) -> Result<usize, KernelError> {
    if !xyz.len().is_multiple_of(3) {
        return Err(KernelError::InputShape {
            what: what.to_string(),
            detail: format!(
                "{} values is not a whole number of [x, y, z] rows",
                xyz.len()
            ),
        });
    }
    Ok(xyz.len() / 3)
}

/// The coordinates as three planes (x..., y..., z...) for the vector loops.
fn planes(xyz: &[f32]) -> [Vec<f32>; 3] {
    [0, 1, 2].map(|axis| xyz.iter().skip(axis).step_by(3).copied().collect())
}
