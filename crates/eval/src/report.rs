//! Tables and files of scores: Markdown, JSON lines, CSV, JSON, and the PNG chart beside them.

use std::path::{Path, PathBuf};

use crate::atomic::write_atomic;
use crate::chart::write_chart;
use crate::error::{EvalError, Result, io};
use crate::evaluate::EvalResult;
use crate::protocol::STAGES;

/// Column titles of the stages: `10%`, `20%`, ..., `100%`.
pub fn stage_labels() -> [String; STAGES] {
    std::array::from_fn(|b| format!("{}%", (b + 1) * 10))
}

/// The Markdown table: one row per result, stage columns and Overall, 2 decimals (cm).
pub fn markdown_table(results: &[EvalResult]) -> String {
    let labels = stage_labels();
    let mut out = format!("| Method | {} | Overall |\n", labels.join(" | "));
    out += &format!("|---|{}---:|\n", "---:|".repeat(STAGES));
    for r in results {
        let cells: Vec<String> = r.stages.iter().map(|v| format!("{v:.2}")).collect();
        out += &format!(
            "| {} | {} | {:.2} |\n",
            markdown_name(&r.name),
            cells.join(" | "),
            r.overall
        );
    }
    out
}

/// One JSON object per result per line: `{"name", "stages", "overall", "recordings", "clips"}`.
pub fn json_lines(results: &[EvalResult]) -> String {
    results
        .iter()
        .map(|r| serde_json::to_string(r).unwrap_or_default() + "\n")
        .collect()
}

/// CSV with a header: `name,10%,...,100%,overall,recordings,clips`, full precision.
pub fn csv_table(results: &[EvalResult]) -> String {
    let mut out = format!(
        "name,{},overall,recordings,clips\n",
        stage_labels().join(",")
    );
    for r in results {
        out += &format!(
            "{},{},{},{},{}\n",
            csv_field(&r.name),
            csv_stages(r),
            r.overall,
            r.recordings,
            r.clips
        );
    }
    out
}

/// The files written by [`write_reports`].
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// `eval.csv`.
    pub csv: PathBuf,
    /// `eval.json` (an array of results).
    pub json: PathBuf,
    /// `eval.png` (grouped bars per stage).
    pub png: PathBuf,
}

/// Writes `eval.csv`, `eval.json` and `eval.png` into `out` (created if missing), each atomically.
pub fn write_reports(results: &[EvalResult], out: &Path) -> Result<ReportFiles> {
    std::fs::create_dir_all(out).map_err(io(out))?;
    let files = ReportFiles {
        csv: out.join("eval.csv"),
        json: out.join("eval.json"),
        png: out.join("eval.png"),
    };
    write_atomic(&files.csv, csv_table(results).as_bytes())?;
    let json = serde_json::to_vec_pretty(results).map_err(|error| EvalError::Json {
        path: files.json.clone(),
        error,
    })?;
    write_atomic(&files.json, &json)?;
    write_chart(results, &files.png)?;
    Ok(files)
}

/// A row name as a Markdown cell: `|` escaped.
pub(crate) fn markdown_name(name: &str) -> String {
    name.replace('|', "\\|")
}

/// A result's stage values as CSV cells, comma-joined, full precision.
pub(crate) fn csv_stages(r: &EvalResult) -> String {
    let stages: Vec<String> = r.stages.iter().map(f64::to_string).collect();
    stages.join(",")
}

/// A CSV field, quoted when it holds a comma, a quote or a newline.
pub(crate) fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}
