//! The paper's evaluation protocol (the authors' eval.py), result folders in the layout of their
//! test_DDP.py, Markdown/CSV/JSON tables (also over seeds), a PNG chart of the stages, and the Random baseline.

mod atomic;
pub mod chart;
pub mod error;
pub mod evaluate;
pub mod numfmt;
pub mod paper;
pub mod protocol;
pub mod random;
pub mod report;
pub mod result_folder;
pub mod seeds;

pub use chart::{DEFAULT_FONT, write_chart, write_chart_with_font};
pub use error::{EvalError, Result};
pub use evaluate::{EvalResult, evaluate_dir};
pub use paper::paper_rows;
pub use protocol::{STAGES, overall};
pub use random::{ClipSource, LabelBox, RandomBaseline, RandomRun, run_random_baseline};
pub use report::{ReportFiles, csv_table, json_lines, markdown_table, write_reports};
pub use result_folder::{ClipFiles, list_clips, read_clip, write_clip_result};
pub use seeds::{RANDOM_ROW, SeededRow, seed_csv, seed_table, write_seed_csv};
