//! Markdown, JSON lines, CSV and the PNG chart.

use egopat3d_eval::{EvalResult, csv_table, json_lines, markdown_table, write_reports};

fn result(name: &str, scale: f64) -> EvalResult {
    let stages = [
        20.36, 19.07, 18.34, 17.43, 15.66, 13.68, 11.57, 9.67, 7.50, 6.60,
    ]
    .map(|v| v * scale);
    EvalResult {
        name: name.into(),
        stages,
        overall: egopat3d_eval::overall(&stages),
        recordings: 3,
        clips: 17,
    }
}

#[test]
fn markdown_has_one_row_per_folder_with_two_decimals() {
    let t = markdown_table(&[result("EgoPAT3Dv2", 1.0), result("Random", 2.0)]);
    let lines: Vec<&str> = t.lines().collect();
    assert_eq!(lines.len(), 4);
    assert_eq!(
        lines[0],
        "| Method | 10% | 20% | 30% | 40% | 50% | 60% | 70% | 80% | 90% | 100% | Overall |"
    );
    assert_eq!(
        lines[2],
        "| EgoPAT3Dv2 | 20.36 | 19.07 | 18.34 | 17.43 | 15.66 | 13.68 | 11.57 | 9.67 | 7.50 | 6.60 | 14.98 |"
    );
    assert!(lines[3].starts_with("| Random | 40.72 | 38.14 |") && lines[3].ends_with("| 29.96 |"));
}

#[test]
fn json_lines_and_csv_carry_every_field() {
    let rs = [result("a", 1.0), result("b,c", 0.5)];
    let j = json_lines(&rs);
    let objs: Vec<serde_json::Value> = j
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(objs.len(), 2);
    assert_eq!(objs[0]["name"], "a");
    assert_eq!(objs[0]["stages"].as_array().unwrap().len(), 10);
    assert_eq!(objs[0]["stages"][9], 6.6);
    assert_eq!(objs[1]["recordings"], 3);
    assert_eq!(objs[1]["clips"], 17);
    assert!((objs[0]["overall"].as_f64().unwrap() - 14.9796).abs() < 1e-4);
    let c = csv_table(&rs);
    let rows: Vec<&str> = c.lines().collect();
    assert_eq!(
        rows[0],
        "name,10%,20%,30%,40%,50%,60%,70%,80%,90%,100%,overall,recordings,clips"
    );
    assert!(rows[1].starts_with("a,20.36,19.07,"));
    assert!(rows[2].starts_with("\"b,c\",10.18,"));
    assert!(rows[2].ends_with(",3,17"));
}

#[test]
fn reports_are_written_and_the_chart_is_a_real_png() {
    let dir = tempfile::tempdir().unwrap();
    let rs = [
        result("EgoPAT3Dv2", 1.0),
        result("Random", 1.6),
        result("third", 0.7),
    ];
    let files = write_reports(&rs, &dir.path().join("out")).unwrap();
    let back: Vec<EvalResult> =
        serde_json::from_slice(&std::fs::read(&files.json).unwrap()).unwrap();
    assert_eq!(back.len(), 3);
    for (b, r) in back.iter().zip(&rs) {
        assert_eq!(
            (&b.name, b.recordings, b.clips),
            (&r.name, r.recordings, r.clips)
        );
        assert!(
            b.stages
                .iter()
                .zip(&r.stages)
                .all(|(x, y)| (x - y).abs() < 1e-12)
        );
        assert!((b.overall - r.overall).abs() < 1e-12);
    }
    assert_eq!(std::fs::read_to_string(&files.csv).unwrap(), csv_table(&rs));
    let img = image::open(&files.png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1400, 700));
    // the three series colours (tab10 blue, orange, green) are all drawn
    for c in [[31, 119, 180], [255, 127, 14], [44, 160, 44]] {
        assert!(
            img.pixels().filter(|p| p.0 == c).count() > 1000,
            "colour {c:?}"
        );
    }
}
