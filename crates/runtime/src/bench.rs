//! The one JSON line per comparison that every bench prints beside its tables, for scripts:
//! `{"bench", "egopat3d", "reference", "unit", "ratio", "rss_mib", "cpu", "peak_fraction"}`,
//! and this machine's measured limits (FMA peak, GEMM rate, bandwidth) the fractions divide by.

use serde::Serialize;

pub use egopat3d_kernels::limits::{Limits, measure as measure_limits};

/// One comparison of egopat3d with the reference.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchLine {
    /// What was measured (`online_f32`, `train_cpu_scale`, ...).
    pub bench: String,
    /// Our figure.
    pub egopat3d: f64,
    /// The reference's, when it ran.
    pub reference: Option<f64>,
    /// `fps` (higher is better) or `s_per_step` (lower is better).
    pub unit: &'static str,
    /// How many times faster egopat3d is: our rate over theirs, or their time over ours.
    pub ratio: Option<f64>,
    /// Peak RSS of ours (MiB), where measured.
    pub rss_mib: Option<f64>,
    /// The CPU's model name and the flags that matter.
    pub cpu: String,
    /// Of the f32 or bf16 FLOP peak, where it applies.
    pub peak_fraction: Option<f64>,
}

impl BenchLine {
    /// A rate comparison (frames per second).
    pub fn fps(bench: &str, egopat3d: f64, reference: Option<f64>) -> BenchLine {
        Self::new(
            bench,
            egopat3d,
            reference,
            "fps",
            reference.map(|r| egopat3d / r),
        )
    }

    /// A time comparison (seconds per training step).
    pub fn s_per_step(bench: &str, egopat3d: f64, reference: Option<f64>) -> BenchLine {
        Self::new(
            bench,
            egopat3d,
            reference,
            "s_per_step",
            reference.map(|r| r / egopat3d),
        )
    }

    fn new(
        bench: &str,
        egopat3d: f64,
        reference: Option<f64>,
        unit: &'static str,
        ratio: Option<f64>,
    ) -> BenchLine {
        BenchLine {
            bench: bench.into(),
            egopat3d,
            reference,
            unit,
            ratio,
            rss_mib: None,
            cpu: cpu_description(),
            peak_fraction: None,
        }
    }

    /// The line, printed on stdout.
    pub fn print(&self) {
        println!(
            "{}",
            serde_json::to_string(self).expect("a BenchLine serializes")
        );
    }
}

/// The median as Python's `statistics.median` takes it (the mean of the middle two of an even
/// count), so that our figures and the reference's are read alike; NaN for none.
pub fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => values[n / 2],
        _ => (values[n / 2 - 1] + values[n / 2]) / 2.0,
    }
}

/// This process's peak resident set (VmHWM), MiB; NaN where it cannot be read.
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

/// `/proc/cpuinfo`'s model name and which of avx2, fma, avx512f, avx512_bf16 and amx_tile its
/// flags list ("unknown CPU" where it cannot be read).
pub fn cpu_description() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    describe(&info)
}

fn describe(cpuinfo: &str) -> String {
    let field = |name: &str| {
        cpuinfo
            .lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == name))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    let model = field("model name").unwrap_or_else(|| "unknown CPU".into());
    let flags = field("flags").unwrap_or_default();
    let has: Vec<&str> = flags.split_whitespace().collect();
    let listed: Vec<String> = ["avx2", "fma", "avx512f", "avx512_bf16", "amx_tile"]
        .iter()
        .map(|f| {
            if has.contains(f) {
                f.to_string()
            } else {
                format!("no {f}")
            }
        })
        .collect();
    format!("{model} ({})", listed.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ratio_is_how_many_times_faster_we_are() {
        let rate = BenchLine::fps("online_f32", 20.0, Some(8.0));
        assert_eq!(rate.ratio, Some(2.5));
        let time = BenchLine::s_per_step("train_cpu_scale", 0.5, Some(0.35));
        assert!((time.ratio.unwrap() - 0.7).abs() < 1e-12);
        assert_eq!(BenchLine::fps("x", 1.0, None).ratio, None);
        let json: serde_json::Value = serde_json::to_value(&time).unwrap();
        for key in [
            "bench",
            "egopat3d",
            "reference",
            "unit",
            "ratio",
            "rss_mib",
            "cpu",
            "peak_fraction",
        ] {
            assert!(json.get(key).is_some(), "{key} missing from {json}");
        }
    }

    /// Python's `statistics.median` gives 8.5, 2 and nan for these.
    #[test]
    fn median_averages_the_middle_two_of_an_even_count() {
        assert_eq!(median(vec![9.0, 12.0, 8.0, 7.0]), 8.5);
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert!(median(Vec::new()).is_nan());
    }

    #[test]
    fn cpu_names_model_and_flags() {
        let info = "processor\t: 0\nmodel name\t: Intel(R) Xeon(R) Platinum 8481C\nflags\t\t: fpu avx2 fma avx512f amx_tile\n";
        assert_eq!(
            describe(info),
            "Intel(R) Xeon(R) Platinum 8481C (avx2, fma, avx512f, no avx512_bf16, amx_tile)"
        );
        assert_eq!(
            describe(""),
            "unknown CPU (no avx2, no fma, no avx512f, no avx512_bf16, no amx_tile)"
        );
    }
}
