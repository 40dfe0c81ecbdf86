//! A thin reader over one HDF5 file that turns every failure into a [`DataError`] naming the
//! file, the HDF5 path and what was expected.

use std::path::{Path, PathBuf};

use hdf5::types::{FloatSize, IntSize, TypeDescriptor};
use hdf5::{IndexType, IterationOrder};

use crate::errors::{DataError, Result};

/// Shape a float dataset must have.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Shape {
    /// Exactly these dimensions.
    Fixed(&'static [usize]),
    /// Two-dimensional with this many columns (any number of rows).
    Cols(usize),
}

impl Shape {
    fn accepts(self, found: &[usize]) -> bool {
        match self {
            Shape::Fixed(dims) => found == dims,
            Shape::Cols(c) => found.len() == 2 && found[1] == c,
        }
    }

    fn describe(self) -> String {
        match self {
            Shape::Fixed(dims) => format!("{dims:?}"),
            Shape::Cols(c) => format!("(N, {c})"),
        }
    }
}

/// One open HDF5 file and its path.
#[derive(Debug, Clone)]
pub(crate) struct H5 {
    path: PathBuf,
    file: hdf5::File,
}

impl H5 {
    /// Opens `path` read-only; `expected` says what the file should be (for messages).
    pub(crate) fn open(path: &Path, expected: &str) -> Result<H5> {
        if !path.is_file() {
            return Err(DataError::MissingFile {
                file: path.to_path_buf(),
                expected: expected.to_string(),
            });
        }
        let file = hdf5::File::open(path).map_err(|source| DataError::Open {
            file: path.to_path_buf(),
            expected: expected.to_string(),
            source,
        })?;
        Ok(H5 {
            path: path.to_path_buf(),
            file,
        })
    }

    /// The file's path as given.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// True when a link exists at `path` (all intermediate groups included).
    pub(crate) fn has(&self, path: &str) -> bool {
        self.file.link_exists(path)
    }

    /// The group at `path`.
    pub(crate) fn group(&self, path: &str, expected: &str) -> Result<hdf5::Group> {
        if !self.has(path) {
            return Err(DataError::MissingGroup {
                file: self.path.clone(),
                path: path.to_string(),
                expected: expected.to_string(),
            });
        }
        self.file.group(path).map_err(|_| DataError::WrongKind {
            file: self.path.clone(),
            path: path.to_string(),
            expected_kind: "group",
            expected: expected.to_string(),
        })
    }

    /// Names of the members of the group at `path`, in increasing name order (h5py's `keys()`).
    pub(crate) fn member_names(&self, path: &str, expected: &str) -> Result<Vec<String>> {
        self.group(path, expected)?
            .member_names_by(IndexType::Name, IterationOrder::Increasing)
            .map_err(|source| self.read_error(path, source))
    }

    /// Number of members of the group at `path`.
    pub(crate) fn member_count(&self, path: &str, expected: &str) -> Result<usize> {
        Ok(self.group(path, expected)?.len() as usize)
    }

    fn dataset(&self, path: &str, expected: &str) -> Result<hdf5::Dataset> {
        if !self.has(path) {
            return Err(DataError::MissingDataset {
                file: self.path.clone(),
                path: path.to_string(),
                expected: expected.to_string(),
            });
        }
        self.file.dataset(path).map_err(|_| DataError::WrongKind {
            file: self.path.clone(),
            path: path.to_string(),
            expected_kind: "dataset",
            expected: expected.to_string(),
        })
    }

    fn descriptor(&self, ds: &hdf5::Dataset, path: &str) -> Result<TypeDescriptor> {
        ds.dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|source| self.read_error(path, source))
    }

    /// A float dataset (float32 or float64 in the file) of the given shape, as f64 in memory
    /// order, with its shape.
    pub(crate) fn read_floats(
        &self,
        path: &str,
        shape: Shape,
        expected: &str,
    ) -> Result<(Vec<f64>, Vec<usize>)> {
        let ds = self.dataset(path, expected)?;
        let dtype = self.descriptor(&ds, path)?;
        if !matches!(dtype, TypeDescriptor::Float(FloatSize::U4 | FloatSize::U8)) {
            return Err(DataError::WrongDtype {
                file: self.path.clone(),
                path: path.to_string(),
                expected: format!("float64 {expected}"),
                found: dtype.to_string(),
            });
        }
        let dims = ds.shape();
        if !shape.accepts(&dims) {
            return Err(DataError::WrongShape {
                file: self.path.clone(),
                path: path.to_string(),
                expected: format!("{} ({expected})", shape.describe()),
                found: dims,
            });
        }
        let data = ds
            .read_raw::<f64>()
            .map_err(|source| self.read_error(path, source))?;
        Ok((data, dims))
    }

    /// A one-dimensional uint8 dataset (encoded image bytes).
    pub(crate) fn read_bytes(&self, path: &str, expected: &str) -> Result<Vec<u8>> {
        let ds = self.dataset(path, expected)?;
        let dtype = self.descriptor(&ds, path)?;
        if dtype != TypeDescriptor::Unsigned(IntSize::U1) {
            return Err(DataError::WrongDtype {
                file: self.path.clone(),
                path: path.to_string(),
                expected: format!("uint8 {expected}"),
                found: dtype.to_string(),
            });
        }
        let dims = ds.shape();
        if dims.len() != 1 {
            return Err(DataError::WrongShape {
                file: self.path.clone(),
                path: path.to_string(),
                expected: format!("(N,) ({expected})"),
                found: dims,
            });
        }
        ds.read_raw::<u8>()
            .map_err(|source| self.read_error(path, source))
    }

    fn read_error(&self, path: &str, source: hdf5::Error) -> DataError {
        DataError::Read {
            file: self.path.clone(),
            path: path.to_string(),
            source,
        }
    }
}
