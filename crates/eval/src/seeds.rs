//! A table over seeds: each row's score on every seed, their mean, their spread and the mean
//! against Random's, so a gap between two rows can be read against the seeds' own noise.

use std::path::{Path, PathBuf};

use crate::atomic::write_atomic;
use crate::error::{Result, io};
use crate::evaluate::EvalResult;
use crate::protocol::{STAGES, overall};
use crate::report::{csv_field, csv_stages, markdown_name, stage_labels};

/// The name of the Random baseline's row, which `/ Random` divides by.
pub const RANDOM_ROW: &str = "random";

/// One row of a table over seeds: its result on each seed, in the order the seeds ran.
#[derive(Debug, Clone)]
pub struct SeededRow {
    /// Row name (preset, config file stem or `random`).
    pub name: String,
    /// (seed, that seed's result).
    pub seeds: Vec<(u64, EvalResult)>,
}

impl SeededRow {
    /// The mean over seeds, stage by stage, named as the row; Overall recomputed from the mean
    /// stages.
    pub fn mean(&self) -> EvalResult {
        let n = self.seeds.len().max(1) as f64;
        let mut stages = [0.0; STAGES];
        for (_, r) in &self.seeds {
            for (s, v) in stages.iter_mut().zip(r.stages) {
                *s += v / n;
            }
        }
        let first = self.seeds.first().map(|(_, r)| r);
        EvalResult {
            name: self.name.clone(),
            overall: overall(&stages),
            stages,
            recordings: first.map_or(0, |r| r.recordings),
            clips: first.map_or(0, |r| r.clips),
        }
    }

    /// Largest minus smallest Overall over the seeds (0 for one seed).
    pub fn spread(&self) -> f64 {
        let overalls = || self.seeds.iter().map(|(_, r)| r.overall);
        let max = overalls().fold(f64::NEG_INFINITY, f64::max);
        let min = overalls().fold(f64::INFINITY, f64::min);
        if self.seeds.is_empty() {
            0.0
        } else {
            max - min
        }
    }
}

/// The seeds of `rows` in first-seen order.
fn seeds_of(rows: &[SeededRow]) -> Vec<u64> {
    let mut seeds = Vec::new();
    for (seed, _) in rows.iter().flat_map(|r| &r.seeds) {
        if !seeds.contains(seed) {
            seeds.push(*seed);
        }
    }
    seeds
}

/// Markdown: `| Method | seed S... | mean | spread | / Random |`, Overall in cm, 2 decimals. A
/// seed a row did not run is blank; `/ Random` (the row's mean over the `random` row's mean) is
/// blank without a `random` row, and for that row itself.
pub fn seed_table(rows: &[SeededRow]) -> String {
    let seeds = seeds_of(rows);
    let random = rows
        .iter()
        .find(|r| r.name == RANDOM_ROW)
        .map(|r| r.mean().overall);
    let titles: Vec<String> = seeds.iter().map(|s| format!("seed {s}")).collect();
    let mut out = format!(
        "| Method | {} | mean | spread | / Random |\n|---|{}---:|---:|---:|\n",
        titles.join(" | "),
        "---:|".repeat(seeds.len())
    );
    for row in rows {
        let cells: Vec<String> = seeds
            .iter()
            .map(|seed| {
                row.seeds
                    .iter()
                    .find(|(s, _)| s == seed)
                    .map_or_else(String::new, |(_, r)| format!("{:.2}", r.overall))
            })
            .collect();
        let mean = row.mean().overall;
        let ratio = match random {
            Some(random) if row.name != RANDOM_ROW => format!("{:.3}x", mean / random),
            _ => String::new(),
        };
        out += &format!(
            "| {} | {} | {mean:.2} | {:.2} | {ratio} |\n",
            markdown_name(&row.name),
            cells.join(" | "),
            row.spread()
        );
    }
    out
}

/// CSV with a header, one line per (row, seed): `name,seed,10%,...,100%,overall`, full precision.
pub fn seed_csv(rows: &[SeededRow]) -> String {
    let mut out = format!("name,seed,{},overall\n", stage_labels().join(","));
    for row in rows {
        for (seed, r) in &row.seeds {
            out += &format!(
                "{},{seed},{},{}\n",
                csv_field(&row.name),
                csv_stages(r),
                r.overall
            );
        }
    }
    out
}

/// Writes [`seed_csv`] to `{out}/eval-seeds.csv` (atomically; `out` created if missing).
pub fn write_seed_csv(rows: &[SeededRow], out: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(out).map_err(io(out))?;
    let path = out.join("eval-seeds.csv");
    write_atomic(&path, seed_csv(rows).as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(stages: [f64; STAGES]) -> EvalResult {
        EvalResult {
            name: "run folder".into(),
            overall: overall(&stages),
            stages,
            recordings: 2,
            clips: 3,
        }
    }

    fn row(name: &str, seeds: &[(u64, f64)]) -> SeededRow {
        SeededRow {
            name: name.into(),
            seeds: seeds
                .iter()
                .map(|&(s, v)| (s, result([v; STAGES])))
                .collect(),
        }
    }

    #[test]
    fn mean_recomputes_overall_from_the_mean_stages() {
        let mut stages = [10.0; STAGES];
        stages[0] = 40.0;
        let two = SeededRow {
            name: "m".into(),
            seeds: vec![(1, result(stages)), (2, result([20.0; STAGES]))],
        };
        let mean = two.mean();
        assert_eq!(mean.stages[0], 30.0);
        assert_eq!(mean.stages[9], 15.0);
        // linspace(2, 1, 10) sums to 15: the first stage weighs 2/15.
        assert!((mean.overall - (15.0 + 15.0 * 2.0 / 15.0)).abs() < 1e-12);
        assert_eq!(
            (mean.name.as_str(), mean.recordings, mean.clips),
            ("m", 2, 3)
        );
    }

    #[test]
    fn the_table_gives_each_seed_the_mean_the_spread_and_the_ratio_to_random() {
        let rows = [
            row("egopat3dv2", &[(11, 10.0), (12, 12.5), (13, 11.0)]),
            row("post+hand", &[(11, 9.0), (13, 9.5)]),
            row("random", &[(11, 30.0), (12, 29.0), (13, 31.0)]),
        ];
        let table = seed_table(&rows);
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(
            lines[0],
            "| Method | seed 11 | seed 12 | seed 13 | mean | spread | / Random |"
        );
        assert_eq!(lines[1], "|---|---:|---:|---:|---:|---:|---:|");
        // 11.17 / 30 = 0.372; the spread is 12.5 - 10.
        assert_eq!(
            lines[2],
            "| egopat3dv2 | 10.00 | 12.50 | 11.00 | 11.17 | 2.50 | 0.372x |"
        );
        assert_eq!(
            lines[3],
            "| post+hand | 9.00 |  | 9.50 | 9.25 | 0.50 | 0.308x |"
        );
        assert_eq!(
            lines[4],
            "| random | 30.00 | 29.00 | 31.00 | 30.00 | 2.00 |  |"
        );
        assert_eq!(lines.len(), 5);
        let alone = seed_table(&rows[..1]);
        assert!(alone.ends_with("| 11.17 | 2.50 |  |\n"), "{alone}");
    }

    #[test]
    fn the_csv_has_a_line_per_row_and_seed() {
        let rows = [
            row("a,b", &[(1, 5.0), (2, 7.0)]),
            row("random", &[(1, 30.0)]),
        ];
        let csv = seed_csv(&rows);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 4);
        assert!(lines[0].starts_with("name,seed,10%,20%,") && lines[0].ends_with(",100%,overall"));
        let five = overall(&[5.0; STAGES]);
        assert_eq!(
            lines[1],
            format!("\"a,b\",1,{}5,{five}", "5,".repeat(STAGES - 1))
        );
        assert!(lines[3].starts_with("random,1,30,"), "{csv}");
        let dir = tempfile::tempdir().unwrap();
        let path = write_seed_csv(&rows, &dir.path().join("new")).unwrap();
        assert_eq!(std::fs::read_to_string(path).unwrap(), csv);
    }
}
