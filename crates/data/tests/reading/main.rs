//! Reading real v1 and v2 HDF5 files written by the tests in the documented layouts.

mod cache;
mod clips;
mod errors;
mod fixture;
mod frames;
mod ground_truth;
mod sensors;
