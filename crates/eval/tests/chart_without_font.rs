//! A missing font gives a chart without text, not a failure (alone in its process, so no font
//! was registered before).

use egopat3d_eval::{EvalResult, write_chart_with_font};

#[test]
fn missing_font_draws_bars_without_text() {
    let dir = tempfile::tempdir().unwrap();
    let stages = [5.0, 4.0, 3.0, 2.0, 1.0, 1.0, 2.0, 3.0, 4.0, 5.0];
    let r = EvalResult {
        name: "x".into(),
        stages,
        overall: egopat3d_eval::overall(&stages),
        recordings: 1,
        clips: 1,
    };
    let png = dir.path().join("eval.png");
    write_chart_with_font(&[r], &png, &dir.path().join("no-such-font.ttf")).unwrap();
    let img = image::open(&png).unwrap().to_rgb8();
    assert!(img.pixels().filter(|p| p.0 == [31, 119, 180]).count() > 1000);
}
