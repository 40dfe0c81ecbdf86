//! The picture of one setting: top (x-y) and side (x-z) views of the workspace box, every
//! clip's TCP path and hand path, the predicted targets over time (light to dark), the true
//! target and, for avoid, the ball of radius r around the TCP's start.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::prelude::*;

use crate::hri::{HriError, HriOptions, Trace};

/// The TrueType font of the labels (Debian's fonts-dejavu-core).
pub const FONT_FILE: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
const FONT: &str = "sans-serif";
const SIZE: (u32, u32) = (1400, 700);

/// Registers the font once; true when labels can be drawn.
fn font_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| match std::fs::read(FONT_FILE) {
        Ok(bytes) => plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            Box::leak(bytes.into_boxed_slice()),
        )
        .is_ok(),
        Err(_) => {
            tracing::warn!(
                "font {FONT_FILE} not found (install fonts-dejavu-core): pictures without labels"
            );
            false
        }
    })
}

/// Draws `traces` into the PNG `path` (atomically).
pub fn draw(
    path: &Path,
    title: &str,
    traces: &[Trace],
    opts: &HriOptions,
    ball: bool,
) -> Result<(), HriError> {
    let fail = |message: String| HriError::Picture {
        path: PathBuf::from(path),
        message,
    };
    let text = font_ready();
    let (w, h) = SIZE;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let root = if text {
            root.titled(title, (FONT, 26))
                .map_err(|e| fail(e.to_string()))?
        } else {
            root
        };
        let panels = root.split_evenly((1, 2));
        for (k, panel) in panels.iter().enumerate() {
            // top view: x, y; side view: x, z
            let j = if k == 0 { 1 } else { 2 };
            view(panel, traces, opts, ball, j, text).map_err(|e| fail(e.to_string()))?;
        }
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    let image = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| fail("image buffer of the wrong size".into()))?;
    let mut png = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| fail(e.to_string()))?;
    egopat3d_data::atomic::write(path, &png.into_inner()).map_err(|e| fail(e.to_string()))
}

fn view<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    traces: &[Trace],
    opts: &HriOptions,
    ball: bool,
    j: usize,
    text: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let ws = opts.limits.workspace;
    let pad = 0.15;
    let mut b = ChartBuilder::on(area);
    b.margin(15).x_label_area_size(40).y_label_area_size(55);
    if text {
        b.caption(
            if j == 1 {
                "top view (x, y)"
            } else {
                "side view (x, z)"
            },
            (FONT, 20),
        );
    }
    let mut chart = b.build_cartesian_2d(
        ws.min[0] - pad..ws.max[0] + pad,
        ws.min[j] - pad..ws.max[j] + pad,
    )?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc("x (m)")
            .y_desc(if j == 1 { "y (m)" } else { "z (m)" })
            .label_style((FONT, 14));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw()?;
    let pt = |p: &[f64; 3]| (p[0], p[j]);
    chart.draw_series(std::iter::once(Rectangle::new(
        [(ws.min[0], ws.min[j]), (ws.max[0], ws.max[j])],
        BLACK.stroke_width(2),
    )))?;
    let grey = RGBColor(150, 150, 150);
    let (orange, blue, red) = (
        RGBColor(255, 127, 14),
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
    );
    if ball && let Some(t) = traces.first() {
        let r = opts.behaviour.radius;
        let circle = (0..=120).map(|k| {
            let a = k as f64 / 120.0 * std::f64::consts::TAU;
            (t.start[0] + r * a.cos(), t.start[j] + r * a.sin())
        });
        let s = chart.draw_series(std::iter::once(PathElement::new(
            circle.collect::<Vec<_>>(),
            grey.stroke_width(1),
        )))?;
        if text {
            s.label(format!("ball r = {r:.3} m around the TCP's start"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
        }
    }
    for (k, t) in traces.iter().enumerate() {
        let first = k == 0 && text;
        let s = chart.draw_series(std::iter::once(PathElement::new(
            t.hand.iter().map(|(_, p)| pt(p)).collect::<Vec<_>>(),
            orange.stroke_width(2),
        )))?;
        if first {
            s.label("hand path").legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], orange.stroke_width(2))
            });
        }
        let n = t.predictions.len().max(1) as f64;
        let s = chart.draw_series(t.predictions.iter().enumerate().map(|(k, p)| {
            let shade = (200.0 * (1.0 - k as f64 / n)) as u8;
            Circle::new(
                pt(p),
                3,
                RGBColor(shade, 160u8.saturating_add(shade / 3), shade).filled(),
            )
        }))?;
        if first {
            s.label("predicted targets (light: early, dark: late)")
                .legend(move |(x, y)| Circle::new((x + 10, y), 3, RGBColor(40, 160, 40).filled()));
        }
        let s = chart.draw_series(std::iter::once(PathElement::new(
            t.tcp.iter().map(|(_, p)| pt(p)).collect::<Vec<_>>(),
            blue.stroke_width(3),
        )))?;
        if first {
            s.label("TCP path").legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], blue.stroke_width(3))
            });
        }
        let s = chart.draw_series(std::iter::once(Cross::new(
            pt(&t.target),
            7,
            red.stroke_width(3),
        )))?;
        if first {
            s.label("true target")
                .legend(move |(x, y)| Cross::new((x + 10, y), 5, red.stroke_width(2)));
        }
    }
    if text {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 13))
            .draw()?;
    }
    Ok(())
}
