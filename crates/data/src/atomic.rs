//! Writes that are never seen half-done: a temporary file in the same folder, synced, then
//! renamed into place. A process killed midway leaves only a hidden `.NAME.tmp*` file, which no
//! reader opens. Every crate that writes results, caches, drawings or checkpoints goes through
//! here: [`write`] for bytes, [`write_with`] for a writer, [`write_at`] for encoders that take a
//! path (image's `save_with_format`, `safetensors::serialize_to_file`).

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use tempfile::NamedTempFile;

/// Writes `path` through `write` into a temporary file beside it, then renames it into place
/// (creating the parent folders first).
pub fn write_with(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let tmp = temp_file(path)?;
    let mut out = BufWriter::new(tmp);
    write(&mut out)?;
    persist(path, out.into_inner().map_err(|e| e.into_error())?)
}

/// Why [`write_at`] failed: the temporary file or the rename, or the caller's encoder.
#[derive(Debug, thiserror::Error)]
pub enum WriteError<E> {
    /// Creating, syncing or renaming the temporary file failed.
    #[error("{0}")]
    Io(#[source] std::io::Error),
    /// The caller's `write` failed.
    #[error("{0}")]
    Write(#[source] E),
}

/// Writes `path` by handing `write` the path of a temporary file beside it (for encoders that
/// write to a path), then syncs it and renames it into place; on any error nothing is renamed
/// and the temporary file is removed.
pub fn write_at<E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), WriteError<E>> {
    let tmp = temp_file(path).map_err(WriteError::Io)?;
    write(tmp.path()).map_err(WriteError::Write)?;
    persist(path, tmp).map_err(WriteError::Io)
}

/// A new empty temporary file `.NAME.tmp*` beside `path` (its folder created first).
fn temp_file(path: &Path) -> std::io::Result<NamedTempFile> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir)?;
    tempfile::Builder::new()
        .prefix(&format!(".{}.tmp", file_name(path)))
        .tempfile_in(dir)
}

/// Syncs a complete temporary file and renames it to `path`.
fn persist(path: &Path, tmp: NamedTempFile) -> std::io::Result<()> {
    // Reopened: an encoder that wrote through the path may have replaced the file.
    std::fs::File::open(tmp.path())?.sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// Writes `bytes` to `path` atomically.
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_with(path, |out| out.write_all(bytes))
}

/// The temporary sibling `.NAME.tmp{pid}` for building a whole folder before renaming it to `path`.
pub fn temp_path(path: &Path) -> PathBuf {
    path.with_file_name(format!(".{}.tmp{}", file_name(path), std::process::id()))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    #[test]
    fn write_replaces_the_whole_file_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/x.txt");
        super::write(&p, b"first").unwrap();
        super::write(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(p.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.txt");
        super::write(&p, b"old").unwrap();
        let err = super::write_with(&p, |out| {
            out.write_all(b"half")?;
            Err(std::io::Error::other("killed"))
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn write_at_renames_what_the_encoder_wrote_and_keeps_its_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("deep/img.bin");
        super::write_at(&p, |tmp| {
            assert_ne!(tmp, p.as_path());
            std::fs::write(tmp, b"encoded")
        })
        .unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"encoded");
        let err = super::write_at(&p, |tmp| {
            std::fs::write(tmp, b"half").unwrap();
            Err("encoder failed")
        })
        .unwrap_err();
        assert!(
            matches!(err, super::WriteError::Write("encoder failed")),
            "{err:?}"
        );
        assert_eq!(std::fs::read(&p).unwrap(), b"encoded");
        assert_eq!(std::fs::read_dir(p.parent().unwrap()).unwrap().count(), 1);
    }
}
