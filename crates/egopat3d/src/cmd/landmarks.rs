//! `egopat3d landmarks`: MediaPipe Hands over every frame the loader uses, into the landmark cache;
//! or, with `--from-sidecar`, a synthetic set's ground-truth landmarks (`hand.source = "synthetic"`).

use std::path::PathBuf;
use std::sync::Arc;

use egopat3d_data::{Cache, Dataset};
use egopat3d_hands::HandsOptions;
use egopat3d_hands::pass::{fill_landmarks, loader_frames};

use egopat3d_runtime::world::World;

use super::common::{DatasetArgs, in_world};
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

/// Runs `egopat3d landmarks`: one process, or one rank of an MPI job (the ranks share the
/// recordings and fill the cache one process fills).
pub fn run(args: Args) -> anyhow::Result<()> {
    in_world(|world| run_in(args, world))
}

fn run_in(args: Args, world: &Arc<World>) -> anyhow::Result<()> {
    let source = args.dataset.require()?;
    let ds = Dataset::open(&source)?;
    let cache = Cache::new(args.cache.clone().unwrap_or_else(Cache::default_root));
    let splits = if args.splits.is_empty() {
        ds.splits()
    } else {
        args.splits.clone()
    };
    if args.from_sidecar {
        // A copy: rank 0 alone makes it while the others wait.
        if !world.is_root() {
            world.barrier();
            return Ok(());
        }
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
        world.barrier();
        return Ok(());
    }
    let one = HandsOptions::single_hand().max_num_hands;
    let mut hands = args.hands.load(args.static_image_mode, one)?;
    let recordings: Vec<_> = loader_frames(&ds, &splits)?
        .into_iter()
        .enumerate()
        .filter_map(|(k, r)| world.owns(k).then_some(r))
        .collect();
    let total: usize = recordings.iter().map(|r| r.frames.len()).sum();
    let params = hands.options().params();
    tracing::info!(splits = ?splits, recordings = recordings.len(), frames = total, %params, "landmark pass");
    let bar = match world.is_root() {
        true => egopat3d_data::progress::bar(total as u64, "landmarks", "frames"),
        false => indicatif::ProgressBar::hidden(),
    };
    let mine = fill_landmarks(&ds, &cache, &recordings, &mut hands, || bar.inc(1))?;
    bar.finish_and_clear();
    let mut counts = [
        mine.frames,
        mine.frames_with_hand,
        mine.recordings_computed,
        mine.recordings_cached,
    ]
    .map(|n| n as f64);
    world.sum(&mut counts);
    if !world.is_root() {
        return Ok(());
    }
    let [
        frames,
        frames_with_hand,
        recordings_computed,
        recordings_cached,
    ] = counts.map(|n| n as usize);
    let report = egopat3d_hands::pass::PassReport {
        frames,
        frames_with_hand,
        recordings_computed,
        recordings_cached,
    };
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
