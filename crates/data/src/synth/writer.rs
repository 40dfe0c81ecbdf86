//! An HDF5 file written under a temporary name and renamed into place only when complete.

use std::path::{Path, PathBuf};

use super::error::SynthError;

/// An HDF5 file being written; `finish` closes it and renames it to its final name.
pub struct H5Writer {
    file: hdf5::File,
    tmp: PathBuf,
    target: PathBuf,
}

/// The temporary name a file is written under: `.NAME.partial` in the same folder.
fn partial_name(target: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    target.with_file_name(format!(".{name}.partial"))
}

impl H5Writer {
    /// Starts writing `target` (as `.target.partial` until `finish`).
    pub fn create(target: &Path) -> Result<H5Writer, SynthError> {
        let tmp = partial_name(target);
        let file = hdf5::File::create(&tmp).map_err(SynthError::hdf5(&tmp, "/"))?;
        Ok(H5Writer {
            file,
            tmp,
            target: target.to_path_buf(),
        })
    }

    /// Writes a dataset of `shape` from row-major `data` at HDF5 `path` (intermediate groups created).
    pub fn write<T: hdf5::H5Type>(
        &self,
        path: &str,
        shape: &[usize],
        data: &[T],
    ) -> Result<(), SynthError> {
        let err = SynthError::hdf5(&self.target, path);
        self.file
            .new_dataset::<T>()
            .shape(shape.to_vec())
            .create(path)
            .and_then(|ds| ds.write_raw(data))
            .map_err(err)
    }

    /// Closes the file and renames it to its final name.
    pub fn finish(self) -> Result<PathBuf, SynthError> {
        self.file
            .close()
            .map_err(SynthError::hdf5(&self.tmp, "/"))?;
        std::fs::rename(&self.tmp, &self.target).map_err(|source| SynthError::Io {
            path: self.target.clone(),
            source,
        })?;
        Ok(self.target)
    }

    /// Closes and deletes the partial file (after an error).
    pub fn abandon(self) {
        let tmp = self.tmp.clone();
        drop(self.file);
        if let Err(e) = std::fs::remove_file(&tmp) {
            tracing::warn!("could not remove partial file {}: {e}", tmp.display());
        }
    }
}
