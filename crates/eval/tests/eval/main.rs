//! The eval crate's integration tests but the font one (alone in its process), one binary.

mod protocol;
mod random;
mod report;
mod result_folder;
