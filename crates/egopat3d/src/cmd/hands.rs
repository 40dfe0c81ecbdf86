//! `egopat3d hands`: MediaPipe Hands on one image; prints (or draws) the landmarks.

use std::path::PathBuf;

use anyhow::Context;
use egopat3d_hands::{
    Complexity, Hands, HandsJson, HandsOptions, draw::draw_hands, load_rgb, model_files, models_dir,
};

/// MediaPipe Hands options shared by `hands` and `landmarks` (mp.solutions.hands' names and defaults).
#[derive(clap::Args, Debug, Clone)]
pub struct HandsFlags {
    /// Directory with MediaPipe's .tflite files (default: $EGOPAT3D_MEDIAPIPE_MODELS, else .cache/mediapipe-models).
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// 0 = lite models, 1 = full models.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(0..=1))]
    pub model_complexity: u8,
    /// Most hands reported per frame (default: 2 for `hands`, mp.solutions.hands' default; 1 for
    /// `landmarks`, the method's "at most one hand", which also skips palm detection while tracking).
    #[arg(long)]
    pub max_num_hands: Option<usize>,
    /// Palm detection score threshold.
    #[arg(long, default_value_t = 0.5)]
    pub min_detection_confidence: f32,
    /// Hand presence threshold (also ends tracking).
    #[arg(long, default_value_t = 0.5)]
    pub min_tracking_confidence: f32,
}

impl HandsFlags {
    /// Loads the models with these options (`max_num_hands` unless the flag gives it).
    pub fn load(&self, static_image_mode: bool, max_num_hands: usize) -> anyhow::Result<Hands> {
        for (name, v) in [
            ("min-detection-confidence", self.min_detection_confidence),
            ("min-tracking-confidence", self.min_tracking_confidence),
        ] {
            anyhow::ensure!(
                (0.0..=1.0).contains(&v),
                "--{name} must be in [0, 1], got {v}"
            );
        }
        let complexity =
            Complexity::from_model_complexity(self.model_complexity).with_context(|| {
                format!(
                    "--model-complexity must be 0 or 1, got {}",
                    self.model_complexity
                )
            })?;
        let files = model_files(&models_dir(self.models.as_deref()), complexity)?;
        let options = HandsOptions {
            static_image_mode,
            max_num_hands: self.max_num_hands.unwrap_or(max_num_hands),
            model_complexity: complexity,
            min_detection_confidence: self.min_detection_confidence,
            min_tracking_confidence: self.min_tracking_confidence,
        };
        Ok(Hands::new(&files, options)?)
    }
}

/// Flags of `egopat3d hands`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Image file (PNG or JPEG; grey, RGBA and 16-bit are converted).
    #[arg(long, value_name = "FILE")]
    pub image: PathBuf,
    /// Print one JSON object {"hands": [...]} instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also write the image with the landmarks drawn.
    #[arg(long, value_name = "OUT.png")]
    pub draw: Option<PathBuf>,
    #[command(flatten)]
    pub hands: HandsFlags,
}

/// Runs `egopat3d hands`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let image = load_rgb(&args.image)?;
    let mut hands = args
        .hands
        .load(true, HandsOptions::default().max_num_hands)?;
    let found = hands.process(&image)?;
    if args.json {
        println!("{}", serde_json::to_string(&HandsJson::new(&found))?);
    } else {
        println!(
            "{}: {} hand(s), {}x{}",
            args.image.display(),
            found.len(),
            image.width(),
            image.height()
        );
        for (i, h) in found.iter().enumerate() {
            println!(
                "hand {i}: {:?} {:.4} (presence {:.4})",
                h.handedness, h.score, h.presence
            );
            for (j, [x, y, z]) in h.landmarks.iter().enumerate() {
                let (px, py) = (x * image.width() as f32, y * image.height() as f32);
                println!("  {j:2}: x {x:.5} y {y:.5} z {z:+.5}  ({px:.1}, {py:.1}) px");
            }
        }
    }
    if let Some(out) = &args.draw {
        let mut drawn = image.clone();
        draw_hands(&mut drawn, &found);
        let tmp = out.with_extension("tmp.png");
        drawn
            .save(&tmp)
            .with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, out).with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(())
}
