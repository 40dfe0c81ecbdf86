//! Weights as released: torchvision ImageNet checkpoints and the authors' EgoPAT3Dv2 checkpoints
//! (`.pth` written by `torch.save`, or `.safetensors`) into our modules, our network back out to
//! safetensors under the authors' key names, and a per-key report of what a file maps to.
//!
//! Files are read by burn-store's readers (`PytorchStore`, `SafetensorsStore`); keys are
//! rewritten by the rules of [`names`]; LSTM gates are split or packed by [`lstm`]; the tensors
//! are applied with burn-store's `PyTorchToBurnAdapter` (Linear weights transposed, norm
//! `weight`/`bias` to `gamma`/`beta`).

mod apply;
pub mod authors;
mod error;
pub mod export;
mod file;
pub mod inspect;
mod lstm;
pub mod names;
pub mod torchvision;

pub use apply::Mismatch;
pub use authors::{load_authors_checkpoint, load_authors_pointcloud_checkpoint};
pub use error::WeightsError;
pub use export::export_safetensors;
pub use file::{StateDict, read_state_dict};
pub use inspect::{KeyReport, inspect_file};
pub use torchvision::{load_torchvision_backbone, load_torchvision_into};

#[cfg(test)]
mod tests;
