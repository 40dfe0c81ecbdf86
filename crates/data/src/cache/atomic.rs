//! Writes that are never seen half-done: a temporary file in the same folder, then rename.

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::errors::{DataError, Result};

/// Writes `path` through `write` into a temporary file beside it, then renames it into place.
/// A process killed midway leaves only a `.tmp*` file, which no reader opens.
pub(crate) fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let err = |action: &'static str| {
        let path = path.to_path_buf();
        move |source| DataError::Cache {
            path,
            action,
            source,
        }
    };
    std::fs::create_dir_all(dir).map_err(err("creating the cache folder"))?;
    let tmp = tempfile::NamedTempFile::new_in(dir).map_err(err("creating a temporary file"))?;
    let mut out = BufWriter::new(tmp);
    write(&mut out).map_err(err("writing a temporary file"))?;
    let tmp = out
        .into_inner()
        .map_err(|e| err("writing a temporary file")(e.into_error()))?;
    tmp.as_file()
        .sync_all()
        .map_err(err("syncing a temporary file"))?;
    tmp.persist(path)
        .map_err(|e| err("renaming a temporary file into place")(e.error))?;
    Ok(())
}
