//! The input pipeline: clips -> normalized frames, landmark features, hand positions and
//! per-frame ground truth -> padded batches, in a deterministic order per (seed, epoch); for
//! the point-cloud rows, drawn points and motion vectors instead of frames.

mod batch;
mod loader;
mod network;
mod order;
mod points;

pub use batch::{ClipBatch, collate};
pub use loader::{ClipLoader, ClipSample};
pub use network::{Inputs, full_batch};
pub use order::{batches, epoch_order, mix_seed};
pub use points::{PointLoader, PointSample, collate_points};
