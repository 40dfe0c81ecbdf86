//! The input pipeline: clips -> normalized frames, landmark features, hand positions and
//! per-frame ground truth -> padded batches, in a deterministic order per (seed, epoch).

mod batch;
mod loader;
mod order;

pub use batch::{ClipBatch, collate};
pub use loader::{ClipLoader, ClipSample};
pub use order::{batches, epoch_order, mix_seed};
