//! `egopat3d synth`: write the synthetic egocentric benchmark in the v1 or v2 layout.

use std::path::PathBuf;

use clap::builder::{PossibleValuesParser, TypedValueParser};
use egopat3d_data::synth::{SynthConfig, SynthOutput, SynthPreset, generate};
use egopat3d_data::{DatasetSource, Layout};

/// Flags of `egopat3d synth`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder (created if missing; files in it are replaced).
    #[arg(long)]
    pub out: PathBuf,
    /// Layout to write: v1 (one dataset.hdf5) or v2 (RGB_dataset.hdf5 + annotation_transformation.hdf5).
    #[arg(long, default_value = "v2", value_parser = PossibleValuesParser::new(["v1", "v2"]).map(|s| if s == "v1" { Layout::V1 } else { Layout::V2 }))]
    pub layout: Layout,
    /// Size: tiny (seconds, tests and CI), small (a few minutes of CPU training), full.
    #[arg(long, default_value = "tiny", value_parser = PossibleValuesParser::new(SynthPreset::ALL.map(SynthPreset::name)).try_map(|s| s.parse::<SynthPreset>()))]
    pub preset: SynthPreset,
    /// Random seed: the same seed and preset give the same bytes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Runs `egopat3d synth`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = SynthConfig {
        preset: args.preset,
        seed: args.seed,
        layout: args.layout,
        out_dir: args.out,
    };
    let start = std::time::Instant::now();
    let out = generate(&cfg)?;
    print!("{}", report(&out));
    println!("generated in {:.1} s", start.elapsed().as_secs_f64());
    Ok(())
}

/// A human summary of what was written.
fn report(out: &SynthOutput) -> String {
    let mut s = String::new();
    let mut line = |t: String| {
        s.push_str(&t);
        s.push('\n');
    };
    match &out.source {
        DatasetSource::V1 { data } => line(format!(
            "v1 data file:       {}  (use --data)",
            data.display()
        )),
        DatasetSource::V2 { rgb, annotations } => {
            line(format!(
                "v2 RGB file:        {}  (use --rgb)",
                rgb.display()
            ));
            line(format!(
                "v2 annotation file: {}  (use --annotations)",
                annotations.display()
            ));
        }
    }
    line(format!("landmark sidecar:   {}", out.landmarks.display()));
    line(format!("manifest:           {}", out.manifest.display()));
    let k = &out.intrinsics;
    line(format!(
        "preset {} seed {}: {}x{} frames, fx {:.4} fy {:.4} cx {:.4} cy {:.4}",
        out.preset.name(),
        out.seed,
        out.width,
        out.height,
        k.fx,
        k.fy,
        k.cx,
        k.cy
    ));
    line(format!("seen scenes:   {}", out.seen_scenes.join(", ")));
    line(format!("unseen scenes: {}", out.unseen_scenes.join(", ")));
    line(format!(
        "{} recordings, {} colour frames",
        out.recordings.len(),
        out.frames
    ));
    line("clips per split (written / yielded by a loader):".to_string());
    for (split, n) in &out.clips_per_split {
        let usable = out.usable_clips_per_split.get(split).copied().unwrap_or(0);
        let recs = out.recordings.iter().filter(|r| &r.split == split).count();
        line(format!(
            "  {split:<20} {n:>5} / {usable:<5} ({recs} recordings)"
        ));
    }
    s
}
