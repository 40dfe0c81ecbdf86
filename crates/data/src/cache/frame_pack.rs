//! Frame packs: every colour frame of one recording, decoded and resized, in one file.
//!
//! Format (little endian): magic `EGP3FRM\x01`, size u32, count u32, then `count` slots of
//! size*size*3 RGB bytes (zeros for a frame that is not decodable), then `count` table
//! entries (frame u32 ascending, status u8: 1 decoded, 0 not decodable), then the trailer
//! `EGP3END\x01`. A pack whose length or trailer does not match its header is ignored and
//! rebuilt.

use std::collections::HashSet;
use std::fs::File;
use std::io::Read;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use indicatif::ProgressBar;

use super::Cache;
use super::key::entry_key;
use super::write_entry;
use crate::dataset::Dataset;
use crate::errors::{DataError, Result};
use crate::frames::RESIZE_FILTER;
use crate::progress;
use crate::types::Clip;

const MAGIC: &[u8; 8] = b"EGP3FRM\x01";
const TRAILER: &[u8; 8] = b"EGP3END\x01";
const HEADER_LEN: u64 = 16;
const ENTRY_LEN: u64 = 5;

/// An opened, checked pack file.
#[derive(Debug)]
pub(crate) struct FramePack {
    file: File,
    path: PathBuf,
    frame_len: usize,
    /// (frame, decoded) ascending by frame.
    table: Vec<(u32, bool)>,
}

impl FramePack {
    /// Opens and checks a pack; Ok(None) when it is absent or does not check (then it is stale
    /// or half-written and must be rebuilt).
    fn open(path: &Path, size: u32) -> Result<Option<FramePack>> {
        let Ok(mut file) = File::open(path) else {
            return Ok(None);
        };
        match Self::check(&mut file, size) {
            Ok((table, frame_len)) => Ok(Some(FramePack {
                file,
                path: path.to_path_buf(),
                frame_len,
                table,
            })),
            Err(why) => {
                tracing::warn!("ignoring frame cache entry {}: {why}", path.display());
                Ok(None)
            }
        }
    }

    fn check(file: &mut File, size: u32) -> std::result::Result<(Vec<(u32, bool)>, usize), String> {
        let len = file.metadata().map_err(|e| e.to_string())?.len();
        let mut header = [0u8; HEADER_LEN as usize];
        file.read_exact(&mut header)
            .map_err(|_| "shorter than its header".to_string())?;
        if &header[..8] != MAGIC {
            return Err("bad magic".to_string());
        }
        let stored_size = u32::from_le_bytes([header[8], header[9], header[10], header[11]]);
        let count = u32::from_le_bytes([header[12], header[13], header[14], header[15]]) as u64;
        if stored_size != size {
            return Err(format!("frame size {stored_size}, expected {size}"));
        }
        let frame_len = (size as u64) * (size as u64) * 3;
        let table_at = HEADER_LEN + count * frame_len;
        let expected = table_at + count * ENTRY_LEN + TRAILER.len() as u64;
        if len != expected {
            return Err(format!("{len} bytes, header says {expected}"));
        }
        let mut raw = vec![0u8; (count * ENTRY_LEN) as usize];
        file.read_exact_at(&mut raw, table_at)
            .map_err(|e| e.to_string())?;
        let table: Vec<(u32, bool)> = raw
            .chunks_exact(ENTRY_LEN as usize)
            .map(|e| (u32::from_le_bytes([e[0], e[1], e[2], e[3]]), e[4] == 1))
            .collect();
        if table.windows(2).any(|w| w[0].0 >= w[1].0) {
            return Err("frame table not ascending".to_string());
        }
        let mut trailer = [0u8; 8];
        file.read_exact_at(&mut trailer, len - 8)
            .map_err(|e| e.to_string())?;
        if &trailer != TRAILER {
            return Err("bad trailer".to_string());
        }
        Ok((table, frame_len as usize))
    }

    /// The cached pixels of `frame`, or None when the pack has no decoded copy of it.
    fn read(&self, frame: usize) -> Result<Option<Vec<u8>>> {
        let Ok(frame) = u32::try_from(frame) else {
            return Ok(None);
        };
        let Ok(slot) = self.table.binary_search_by_key(&frame, |e| e.0) else {
            return Ok(None);
        };
        if !self.table[slot].1 {
            return Ok(None);
        }
        let mut out = vec![0u8; self.frame_len];
        let at = HEADER_LEN + slot as u64 * self.frame_len as u64;
        self.file
            .read_exact_at(&mut out, at)
            .map_err(|source| DataError::Cache {
                path: self.path.clone(),
                action: "reading a frame",
                source,
            })?;
        Ok(Some(out))
    }
}

/// Decodes every frame of a recording (in parallel) and writes its pack.
fn write_pack(
    ds: &Dataset,
    scene: &str,
    recording: &str,
    size: u32,
    path: &Path,
    bar: &ProgressBar,
) -> Result<()> {
    let frames = ds.frame_numbers(scene, recording)?;
    let frame_len = (size as usize) * (size as usize) * 3;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let batch = threads * 4;
    write_entry(path, |out| {
        out.write_all(MAGIC)?;
        out.write_all(&size.to_le_bytes())?;
        out.write_all(&(frames.len() as u32).to_le_bytes())?;
        let mut table = Vec::with_capacity(frames.len() * ENTRY_LEN as usize);
        for chunk in frames.chunks(batch) {
            let decoded = decode_batch(ds, scene, recording, chunk, size, threads);
            for (frame, pixels) in chunk.iter().zip(&decoded) {
                let frame = u32::try_from(*frame)
                    .map_err(|_| std::io::Error::other("frame number beyond u32"))?;
                table.extend_from_slice(&frame.to_le_bytes());
                table.push(u8::from(pixels.is_some()));
                match pixels {
                    Some(p) => out.write_all(p)?,
                    None => out.write_all(&vec![0u8; frame_len])?,
                }
            }
            bar.inc(chunk.len() as u64);
        }
        out.write_all(&table)?;
        out.write_all(TRAILER)
    })
}

/// Decodes `frames` on `threads` threads; None for a frame that cannot be read or decoded
/// (reported when it is asked for).
fn decode_batch(
    ds: &Dataset,
    scene: &str,
    recording: &str,
    frames: &[usize],
    size: u32,
    threads: usize,
) -> Vec<Option<Vec<u8>>> {
    let per = frames.len().div_ceil(threads).max(1);
    std::thread::scope(|s| {
        let workers: Vec<_> = frames
            .chunks(per)
            .map(|part| {
                let worker = s.spawn(move || {
                    part.iter()
                        .map(|&f| match ds.frame_rgb(scene, recording, f, size) {
                            Ok(p) => Some(p),
                            Err(e) => {
                                tracing::warn!("frame cache: {e}");
                                None
                            }
                        })
                        .collect::<Vec<_>>()
                });
                (part.len(), worker)
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|(n, w)| w.join().unwrap_or_else(|_| vec![None; n]))
            .collect()
    })
}

impl Cache {
    /// Colour frame `frame` of a recording as `size * size * 3` RGB bytes, from the cache;
    /// the first request for a recording fills its whole pack (every frame decoded once).
    pub fn frame(
        &self,
        ds: &Dataset,
        scene: &str,
        recording: &str,
        frame: usize,
        size: u32,
    ) -> Result<Vec<u8>> {
        let pack = self.pack(ds, scene, recording, size, None)?;
        match pack.read(frame)? {
            Some(pixels) => Ok(pixels),
            // Not decodable or not in the recording: decoding it again gives the exact error.
            None => ds.frame_rgb(scene, recording, frame, size),
        }
    }

    /// Fills the frame packs of every recording `clips` use (a progress bar over all frames).
    pub fn fill_frames(&self, ds: &Dataset, clips: &[Clip], size: u32) -> Result<()> {
        let mut seen = HashSet::new();
        let recordings: Vec<(&str, &str)> = clips
            .iter()
            .map(|c| (c.scene.as_str(), c.recording.as_str()))
            .filter(|r| seen.insert(*r))
            .collect();
        let mut total = 0;
        for (scene, recording) in &recordings {
            total += ds.frame_count(scene, recording)? as u64;
        }
        let what = format!("frame cache ({} recordings)", recordings.len());
        let bar = progress::bar(total, what, "frames");
        for (scene, recording) in recordings {
            self.pack(ds, scene, recording, size, Some(&bar))?;
        }
        bar.finish_and_clear();
        Ok(())
    }

    /// Path of a recording's pack for frames of `size`.
    fn pack_path(&self, ds: &Dataset, scene: &str, recording: &str, size: u32) -> Result<PathBuf> {
        let group = ds.layout().color_group(scene, recording);
        let params = format!("rgb8:{size}x{size}:{RESIZE_FILTER}");
        let key = entry_key(ds.frames_file(), &group, &params)?;
        Ok(self.root.join("frames").join(format!("{key}.pack")))
    }

    /// The checked pack of a recording, filled first when absent or unreadable.
    fn pack(
        &self,
        ds: &Dataset,
        scene: &str,
        recording: &str,
        size: u32,
        bar: Option<&ProgressBar>,
    ) -> Result<Arc<FramePack>> {
        if size == 0 {
            return Err(DataError::InvalidParameter {
                name: "frame size",
                value: size.to_string(),
                expected: "at least 1 pixel".to_string(),
            });
        }
        let path = self.pack_path(ds, scene, recording, size)?;
        if let Some(pack) = lock(&self.packs).get(&path) {
            return Ok(pack.clone());
        }
        let fill_lock = lock(&self.fills).entry(path.clone()).or_default().clone();
        let _filling = lock(&fill_lock);
        if let Some(pack) = lock(&self.packs).get(&path) {
            return Ok(pack.clone());
        }
        let pack = match FramePack::open(&path, size)? {
            Some(pack) => pack,
            None => {
                let own;
                let bar = match bar {
                    Some(b) => b,
                    None => {
                        let count = ds.frame_count(scene, recording)? as u64;
                        own = progress::bar(
                            count,
                            format!("frame cache {scene}/{recording}"),
                            "frames",
                        );
                        &own
                    }
                };
                tracing::info!("filling frame cache for {scene}/{recording} ({size}x{size})");
                write_pack(ds, scene, recording, size, &path, bar)?;
                FramePack::open(&path, size)?.ok_or_else(|| DataError::Cache {
                    path: path.clone(),
                    action: "reading back a pack just written",
                    source: std::io::Error::other("the pack does not check"),
                })?
            }
        };
        let pack = Arc::new(pack);
        lock(&self.packs).insert(path, pack.clone());
        Ok(pack)
    }
}

/// Locks a mutex, going on after a panic elsewhere (the data behind it stays consistent:
/// maps of checked packs and of fill locks).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}
