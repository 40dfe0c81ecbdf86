//! Tests of the backbones: parameter counts, torchvision keys, shapes, forward correctness.

mod forward;
mod keys;
mod naive;
mod params;
