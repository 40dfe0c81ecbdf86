//! Result folders in the layout of the authors' test_DDP.py:
//! `{scene}/{recording}/{start}-{end}.txt` holds one `x,y,z` line per frame (Python `str(float)`),
//! `{start}-{end}_gt.txt` the ground truth as `numpy.savetxt` writes it (`%.18e`, space, `\n`).

use std::path::{Path, PathBuf};

use crate::atomic::write_atomic;
use crate::error::{EvalError, Result, io};
use crate::numfmt::{python_float, savetxt_float};

/// Rows of `x, y, z` points, one per frame (metres).
pub type Points = Vec<[f64; 3]>;

/// One clip's pair of files in a result folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClipFiles {
    /// Scene folder name, e.g. `bathroomCabinet`.
    pub scene: String,
    /// Recording folder name, e.g. `bathroomCabinet_1`.
    pub recording: String,
    /// First index s of the clip (its name's first number).
    pub start: usize,
    /// Last colour frame e of the clip (its name's second number).
    pub end: usize,
    /// `{start}-{end}.txt`: the predictions.
    pub pred: PathBuf,
    /// `{start}-{end}_gt.txt`: the ground truth.
    pub gt: PathBuf,
}

/// Writes one clip's predictions and ground truth (gt first, each file atomically), creating
/// `dir/scene/recording`.
pub fn write_clip_result(
    dir: &Path,
    scene: &str,
    recording: &str,
    start: usize,
    end: usize,
    preds: &[[f64; 3]],
    gt: &[[f64; 3]],
) -> Result<()> {
    let what = format!("{scene}/{recording}/{start}-{end}");
    let bad = |message: String| EvalError::BadClip {
        what: what.clone(),
        message,
    };
    for name in [scene, recording] {
        if name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\']) {
            return Err(bad(format!("{name:?} is not a folder name")));
        }
    }
    if preds.len() != gt.len() || preds.is_empty() {
        return Err(bad(format!(
            "{} predictions and {} ground-truth rows (need the same, at least 1)",
            preds.len(),
            gt.len()
        )));
    }
    let rows = preds.iter().chain(gt);
    if let Some(i) = rows.clone().position(|p| p.iter().any(|v| !v.is_finite())) {
        let which = if i < preds.len() {
            "prediction"
        } else {
            "ground truth"
        };
        return Err(bad(format!(
            "{which} row {} is not finite",
            i % preds.len() + 1
        )));
    }
    let folder = dir.join(scene).join(recording);
    std::fs::create_dir_all(&folder).map_err(io(&folder))?;
    let gt_text: String = gt
        .iter()
        .map(|r| format!("{}\n", r.map(savetxt_float).join(" ")))
        .collect();
    let pred_text: String = preds
        .iter()
        .map(|r| format!("{}\n", r.map(python_float).join(",")))
        .collect();
    write_atomic(
        &folder.join(format!("{start}-{end}_gt.txt")),
        gt_text.as_bytes(),
    )?;
    write_atomic(
        &folder.join(format!("{start}-{end}.txt")),
        pred_text.as_bytes(),
    )
}

/// Every clip of a result folder, sorted by scene, recording, start, end. Only
/// `{scene}/{recording}/{start}-{end}.txt` counts (so eval.py's `newfigure/` and our own
/// `eval.*` files are ignored); each needs its `_gt.txt` beside it.
pub fn list_clips(dir: &Path) -> Result<Vec<ClipFiles>> {
    let mut clips = Vec::new();
    for scene in sorted_entries(dir)? {
        if !scene.is_dir() {
            continue;
        }
        for recording in sorted_entries(&scene)? {
            if !recording.is_dir() {
                continue;
            }
            for file in sorted_entries(&recording)? {
                let Some((start, end)) = clip_name(&file) else {
                    continue;
                };
                let gt = recording.join(format!("{start}-{end}_gt.txt"));
                if !gt.is_file() {
                    return Err(EvalError::MissingGroundTruth { pred: file, gt });
                }
                clips.push(ClipFiles {
                    scene: file_name(&scene),
                    recording: file_name(&recording),
                    start,
                    end,
                    pred: file,
                    gt,
                });
            }
        }
    }
    clips.sort_by(|a, b| {
        (&a.scene, &a.recording, a.start, a.end).cmp(&(&b.scene, &b.recording, b.start, b.end))
    });
    if clips.is_empty() {
        return Err(EvalError::NoResults {
            path: dir.to_path_buf(),
        });
    }
    Ok(clips)
}

/// Reads a clip's predictions and ground truth; they must have the same number of rows.
pub fn read_clip(clip: &ClipFiles) -> Result<(Points, Points)> {
    let pred = read_predictions(&clip.pred)?;
    let gt = read_ground_truth(&clip.gt)?;
    if pred.len() != gt.len() {
        return Err(EvalError::LengthMismatch {
            pred: clip.pred.clone(),
            gt: clip.gt.clone(),
            pred_rows: pred.len(),
            gt_rows: gt.len(),
        });
    }
    Ok((pred, gt))
}

/// Reads a prediction file as eval.py's `extract_predictxyz` does: each line split on `,`, the
/// first three fields parsed; lines with fewer than three fields are dropped when they trail the
/// data (eval.py's "extra number at the end"), an error anywhere else (eval.py would misalign rows).
pub fn read_predictions(path: &Path) -> Result<Points> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let mut rows = Vec::new();
    let mut short_line = None;
    for (k, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() < 3 {
            short_line.get_or_insert(k + 1);
            continue;
        }
        if let Some(line) = short_line {
            return Err(parse_error(
                path,
                line,
                "fewer than 3 comma-separated fields",
            ));
        }
        rows.push(parse_row(path, k + 1, &fields[..3])?);
    }
    if let Some(line) = short_line {
        tracing::warn!(
            "{}:{line}: trailing line with fewer than 3 fields ignored",
            path.display()
        );
    }
    non_empty(path, rows)
}

/// Reads a ground-truth file as `numpy.loadtxt` does by default: whitespace-separated, `#` starts
/// a comment, blank lines skipped; every row must hold exactly 3 numbers.
pub fn read_ground_truth(path: &Path) -> Result<Points> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let mut rows = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let data = line.split('#').next().unwrap_or("");
        let fields: Vec<&str> = data.split_whitespace().collect();
        match fields.len() {
            0 => continue,
            3 => rows.push(parse_row(path, k + 1, &fields)?),
            n => {
                return Err(parse_error(
                    path,
                    k + 1,
                    &format!("{n} columns, expected 3"),
                ));
            }
        }
    }
    non_empty(path, rows)
}

/// Parses three fields as finite floats (surrounding whitespace allowed, as Python's `float`).
fn parse_row(path: &Path, line: usize, fields: &[&str]) -> Result<[f64; 3]> {
    let mut row = [0.0f64; 3];
    for (v, field) in row.iter_mut().zip(fields) {
        let field = field.trim();
        *v = field
            .parse()
            .map_err(|_| parse_error(path, line, &format!("{field:?} is not a number")))?;
        if !v.is_finite() {
            return Err(parse_error(path, line, &format!("{field:?} is not finite")));
        }
    }
    Ok(row)
}

fn parse_error(path: &Path, line: usize, message: &str) -> EvalError {
    EvalError::Parse {
        path: path.to_path_buf(),
        line,
        message: message.to_string(),
    }
}

fn non_empty(path: &Path, rows: Points) -> Result<Points> {
    if rows.is_empty() {
        return Err(EvalError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(rows)
}

/// `(start, end)` of a file named `{start}-{end}.txt`.
fn clip_name(path: &Path) -> Option<(usize, usize)> {
    let stem = path.file_name()?.to_str()?.strip_suffix(".txt")?;
    let (s, e) = stem.split_once('-')?;
    let digits = |t: &str| !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit());
    (digits(s) && digits(e)).then(|| Some((s.parse().ok()?, e.parse().ok()?)))?
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut entries = std::fs::read_dir(dir)
        .and_then(|rd| {
            rd.map(|e| e.map(|e| e.path()))
                .collect::<std::io::Result<Vec<_>>>()
        })
        .map_err(io(dir))?;
    entries.sort();
    Ok(entries)
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}
