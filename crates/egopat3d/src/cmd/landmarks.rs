//! `egopat3d landmarks`: MediaPipe Hands over every frame the loader uses, into the landmark cache;
//! or, with `--from-sidecar`, a synthetic set's ground-truth landmarks (`hand.source = "synthetic"`).

use std::path::PathBuf;

use egopat3d_data::{Cache, Dataset};
use egopat3d_hands::HandsOptions;
use egopat3d_hands::pass::{fill_landmarks, loader_frames};

use super::common::DatasetArgs;
use super::hands::HandsFlags;

/// Flags of `egopat3d landmarks`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Split(s) to cover (repeatable; default: every split in the file).
    #[arg(long = "split", value_name = "S")]
    pub splits: Vec<String>,
    /// A fresh palm detection on every frame (the reference's behaviour) instead of tracking.
    #[arg(long = "static")]
    pub static_image_mode: bool,
    /// Copy a synthetic set's ground-truth landmarks (its `landmarks.hdf5` sidecar) into the
    /// cache instead of running MediaPipe: the entry `hand.source = "synthetic"` reads.
    #[arg(long)]
    pub from_sidecar: bool,
    /// With --from-sidecar: the sidecar file (default: `landmarks.hdf5` beside the dataset file).
    #[arg(long, value_name = "FILE", requires = "from_sidecar")]
    pub sidecar: Option<PathBuf>,
    /// Cache root (default: $EGOPAT3D_CACHE, else .cache/egopat3d).
    #[arg(long, value_name = "DIR")]
    pub cache: Option<PathBuf>,
    #[command(flatten)]
    pub hands: HandsFlags,
}

/// Runs `egopat3d landmarks`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let source = args.dataset.require()?;
    let ds = Dataset::open(&source)?;
    let cache = Cache::new(args.cache.clone().unwrap_or_else(Cache::default_root));
    let splits = if args.splits.is_empty() {
        ds.splits()
    } else {
        args.splits.clone()
    };
    if args.from_sidecar {
        let sidecar = args
            .sidecar
            .clone()
            .unwrap_or_else(|| source.landmarks_sidecar());
        let fill = cache.fill_landmarks_from_sidecar(&ds, &sidecar, &splits)?;
        println!(
            "{}: {} of {} frames have a hand; {} recordings copied, {} already cached, in {}",
            sidecar.display(),
            fill.frames_with_hand,
            fill.frames,
            fill.recordings_written,
            fill.recordings_cached,
            cache.root().display()
        );
        return Ok(());
    }
    let one = HandsOptions::single_hand().max_num_hands;
    let mut hands = args.hands.load(args.static_image_mode, one)?;
    let recordings = loader_frames(&ds, &splits)?;
    let total: usize = recordings.iter().map(|r| r.frames.len()).sum();
    let params = hands.options().params();
    tracing::info!(splits = ?splits, recordings = recordings.len(), frames = total, %params, "landmark pass");
    let bar = egopat3d_data::progress::bar(total as u64, "landmarks", "frames");
    let report = fill_landmarks(&ds, &cache, &recordings, &mut hands, || bar.inc(1))?;
    bar.finish_and_clear();
    let share = if report.frames > 0 {
        100.0 * report.frames_with_hand as f64 / report.frames as f64
    } else {
        0.0
    };
    println!(
        "{params}: {} of {} frames have a hand ({share:.1}%); {} recordings computed, {} already cached, in {}",
        report.frames_with_hand,
        report.frames,
        report.recordings_computed,
        report.recordings_cached,
        cache.root().display()
    );
    Ok(())
}
