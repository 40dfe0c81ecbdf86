//! Table I of the paper (EgoPAT3Dv2's seen test set of the released data, cm) by preset name:
//! what `table` prints beside its own rows.

use crate::evaluate::EvalResult;
use crate::protocol::STAGES;

/// One printed row: the preset (or `random`), its Overall and its 10 stages, as the paper prints
/// them.
type Row = (&'static str, f64, [f64; STAGES]);

/// Table I, row by row.
pub const TABLE_I: [Row; 14] = [
    (
        "random",
        49.44,
        [
            50.83, 47.43, 47.74, 49.01, 47.99, 50.06, 47.30, 48.67, 50.01, 48.45,
        ],
    ),
    (
        "egopat3d_vf",
        18.75,
        [
            23.45, 21.73, 20.11, 18.71, 17.52, 16.65, 16.15, 16.02, 15.97, 16.15,
        ],
    ),
    (
        "egopat3d",
        16.70,
        [
            20.76, 19.15, 17.85, 16.84, 15.72, 15.01, 14.54, 14.29, 14.23, 14.35,
        ],
    ),
    (
        "convnext_only",
        15.90,
        [
            20.63, 19.65, 18.84, 17.69, 16.02, 14.34, 12.67, 11.13, 10.11, 9.79,
        ],
    ),
    (
        "resnet50_only",
        16.39,
        [
            20.69, 19.82, 18.92, 17.73, 16.09, 14.71, 13.33, 12.30, 11.78, 11.67,
        ],
    ),
    (
        "post+hand",
        15.59,
        [
            20.81, 19.78, 19.02, 17.96, 16.28, 14.34, 12.23, 10.43, 8.20, 7.06,
        ],
    ),
    (
        "post+lhand+ltime",
        15.66,
        [
            21.72, 20.58, 19.68, 18.33, 16.22, 13.79, 11.46, 9.59, 7.50, 6.59,
        ],
    ),
    (
        "hand+lhand+ltime",
        15.41,
        [
            20.38, 19.09, 18.36, 17.38, 15.71, 13.96, 12.11, 10.42, 9.32, 8.82,
        ],
    ),
    (
        "post+hand+lhand",
        15.63,
        [
            20.56, 19.81, 19.13, 18.27, 16.49, 14.43, 12.24, 11.38, 8.10, 6.94,
        ],
    ),
    (
        "post+hand+ltime",
        15.60,
        [
            20.90, 19.65, 18.86, 17.89, 16.35, 14.39, 12.30, 10.51, 8.22, 7.08,
        ],
    ),
    (
        "resnet101_replace",
        15.54,
        [
            20.98, 19.95, 19.33, 18.22, 16.28, 13.96, 11.70, 9.90, 7.67, 7.05,
        ],
    ),
    (
        "egopat3dv2_transformer",
        16.09,
        [
            20.73, 19.81, 19.12, 18.37, 16.91, 15.12, 13.11, 11.49, 9.16, 8.14,
        ],
    ),
    (
        "egopat3dv2_full",
        16.19,
        [
            21.22, 19.50, 18.43, 17.53, 16.25, 14.81, 13.34, 12.26, 10.80, 10.09,
        ],
    ),
    (
        "egopat3dv2",
        14.97,
        [
            20.36, 19.07, 18.34, 17.43, 15.66, 13.68, 11.57, 9.67, 7.50, 6.60,
        ],
    ),
];

/// The paper's rows for those of `rows` that are Table I rows, in the same order, named as
/// ours; the counts are zero (the paper gives none).
pub fn paper_rows(rows: &[EvalResult]) -> Vec<EvalResult> {
    rows.iter()
        .filter_map(|r| TABLE_I.iter().find(|(name, ..)| *name == r.name))
        .map(|&(name, overall, stages)| EvalResult {
            name: name.to_string(),
            stages,
            overall,
            recordings: 0,
            clips: 0,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::overall;

    #[test]
    fn the_printed_overall_is_the_protocols_of_the_printed_stages_but_in_two_rows() {
        for (name, printed, stages) in TABLE_I {
            let ours = overall(&stages);
            // the paper's own inconsistencies: Random's Overall is not its stages' (48.76), nor
            // is Post+Hand+L^Hand's (15.71)
            if matches!(name, "random" | "post+hand+lhand") {
                assert!((ours - printed).abs() > 0.05, "{name}: {ours}");
            } else {
                assert!(
                    (ours - printed).abs() <= 0.0105,
                    "{name}: {ours} vs {printed}"
                );
            }
        }
    }

    #[test]
    fn only_table_i_rows_are_given_in_our_order() {
        let row = |name: &str| EvalResult {
            name: name.into(),
            stages: [1.0; STAGES],
            overall: 1.0,
            recordings: 1,
            clips: 1,
        };
        let rows = [
            row("egopat3dv2_hand_depth"),
            row("convnext_only"),
            row("random"),
        ];
        let paper = paper_rows(&rows);
        let names: Vec<&str> = paper.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["convnext_only", "random"]);
        assert_eq!(paper[0].overall, 15.90);
        assert_eq!(paper[1].stages[0], 50.83);
    }
}
