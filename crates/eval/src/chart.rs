//! The PNG bar chart of the stages: one group of bars per stage, one bar (and legend entry,
//! with its Overall) per result folder.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::atomic::write_atomic;
use crate::error::{EvalError, Result};
use crate::evaluate::EvalResult;
use crate::protocol::STAGES;

/// The TrueType font the chart's text uses (Debian's fonts-dejavu-core).
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

const SIZE: (u32, u32) = (1400, 700);
const FONT: &str = "sans-serif";
/// matplotlib's tab10 colours, then black and five of tab20's light ones: one per result
/// folder, so that every row of Table I and Random differ (repeating after sixteen).
const COLORS: [RGBColor; 16] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 0),
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(255, 152, 150),
    RGBColor(197, 176, 213),
];

/// Draws the chart of `results` into the PNG `path` (atomically), with text in [`DEFAULT_FONT`].
pub fn write_chart(results: &[EvalResult], path: &Path) -> Result<()> {
    write_chart_with_font(results, path, Path::new(DEFAULT_FONT))
}

/// As [`write_chart`] with the font file `font`; when it cannot be loaded the chart is drawn
/// without any text and a warning is logged.
pub fn write_chart_with_font(results: &[EvalResult], path: &Path, font: &Path) -> Result<()> {
    let with_text = font_ready(font);
    if !with_text {
        tracing::warn!(
            "font {} not found (install fonts-dejavu-core): {} is drawn without text",
            font.display(),
            path.display()
        );
    }
    let (w, h) = SIZE;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    draw(results, &mut buf, with_text).map_err(|message| EvalError::Chart {
        path: path.to_path_buf(),
        message,
    })?;
    let png = encode_png(buf, SIZE).map_err(|message| EvalError::Chart {
        path: path.to_path_buf(),
        message,
    })?;
    write_atomic(path, &png)
}

/// Registers `font` with plotters once per process; true when text can be drawn.
fn font_ready(font: &Path) -> bool {
    static LOADED: Mutex<Option<PathBuf>> = Mutex::new(None);
    let Ok(mut loaded) = LOADED.lock() else {
        return false;
    };
    if loaded.is_some() {
        return true;
    }
    let Ok(bytes) = std::fs::read(font) else {
        return false;
    };
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    if plotters::style::register_font(FONT, FontStyle::Normal, bytes).is_err() {
        return false;
    }
    *loaded = Some(font.to_path_buf());
    true
}

fn draw(
    results: &[EvalResult],
    buf: &mut [u8],
    with_text: bool,
) -> std::result::Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let root = BitMapBackend::with_buffer(buf, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let top = results
        .iter()
        .flat_map(|r| r.stages)
        .fold(0.0f64, f64::max)
        .max(1.0);
    // room above the tallest bar for its value label and the legend (one line per folder)
    let headroom = 1.12 + 0.06 * results.len() as f64;
    let mut builder = ChartBuilder::on(&root);
    builder
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(70);
    if with_text {
        builder.caption(
            "Error per stage of normalized time (Overall in brackets)",
            (FONT, 28),
        );
    }
    let mut chart = builder
        .build_cartesian_2d(0.0..STAGES as f64, 0.0..top * headroom)
        .map_err(|e| err(&e))?;
    let mut mesh = chart.configure_mesh();
    mesh.disable_x_mesh().x_labels(0);
    if with_text {
        mesh.x_desc("normalized time")
            .y_desc("error (cm)")
            .label_style((FONT, 18))
            .axis_desc_style((FONT, 20));
    } else {
        mesh.y_labels(0);
    }
    mesh.draw().map_err(|e| err(&e))?;

    let group = 0.8;
    let width = group / results.len().max(1) as f64;
    for (k, r) in results.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let left = |b: usize| b as f64 + (1.0 - group) / 2.0 + k as f64 * width;
        let bars = chart
            .draw_series((0..STAGES).map(|b| {
                Rectangle::new(
                    [(left(b), 0.0), (left(b) + width * 0.92, r.stages[b])],
                    color.filled(),
                )
            }))
            .map_err(|e| err(&e))?;
        if with_text {
            bars.label(format!("{} [{:.2}]", r.name, r.overall))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 14, y + 6)], color.filled())
                });
            if results.len() <= 3 {
                let size = if results.len() == 1 { 16 } else { 13 };
                let style = TextStyle::from((FONT, size).into_font())
                    .pos(Pos::new(HPos::Center, VPos::Bottom));
                chart
                    .draw_series((0..STAGES).map(|b| {
                        Text::new(
                            format!("{:.2}", r.stages[b]),
                            (left(b) + width * 0.46, r.stages[b] + top * 0.01),
                            style.clone(),
                        )
                    }))
                    .map_err(|e| err(&e))?;
            }
        }
    }
    if with_text {
        // Stage names centred under each group (the f64 axis itself carries no x labels).
        let style = TextStyle::from((FONT, 18).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
        for b in 0..STAGES {
            let (x, y) = chart.backend_coord(&(b as f64 + 0.5, 0.0));
            root.draw(&Text::new(
                format!("{}-{}%", b * 10, b * 10 + 10),
                (x, y + 8),
                style.clone(),
            ))
            .map_err(|e| err(&e))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 18))
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

fn encode_png(buf: Vec<u8>, (w, h): (u32, u32)) -> std::result::Result<Vec<u8>, String> {
    let image = image::RgbImage::from_raw(w, h, buf).ok_or("image buffer of the wrong size")?;
    let mut png = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| e.to_string())?;
    Ok(png.into_inner())
}
