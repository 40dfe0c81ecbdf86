//! Flags shared by several subcommands.

use std::path::PathBuf;
use std::sync::Arc;

use burn::prelude::Device;
use egopat3d_data::DatasetSource;
use egopat3d_runtime::world::World;

/// A dataset on the command line: `--data FILE` (v1) or `--rgb FILE --annotations FILE` (v2).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct DatasetArgs {
    /// EgoPAT3D (v1) HDF5 file.
    #[arg(long, conflicts_with_all = ["rgb", "annotations"])]
    pub data: Option<PathBuf>,
    /// EgoPAT3Dv2 RGB HDF5 file (with --annotations).
    #[arg(long, requires = "annotations")]
    pub rgb: Option<PathBuf>,
    /// EgoPAT3Dv2 annotation/transformation HDF5 file (with --rgb).
    #[arg(long, requires = "rgb")]
    pub annotations: Option<PathBuf>,
}

impl DatasetArgs {
    /// The dataset named, or None when no flag was given.
    pub fn source(&self) -> Option<DatasetSource> {
        DatasetSource::from_paths(
            self.data.as_ref(),
            self.rgb.as_ref(),
            self.annotations.as_ref(),
        )
    }

    /// The dataset named, or an error saying which flags to give.
    pub fn require(&self) -> anyhow::Result<DatasetSource> {
        self.source().ok_or_else(|| {
            anyhow::anyhow!(
                "no dataset given: pass --data FILE (v1) or --rgb FILE --annotations FILE (v2)"
            )
        })
    }
}

/// `--device` of the commands that run the network.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct DeviceArgs {
    /// Device to compute on: flex, wgpu[:N|:cpu], vulkan[:N|:cpu] or cuda[:N], as built in
    /// (default: $BURN_DEVICE, else a built-in GPU backend, else flex).
    #[arg(long, value_name = "DEVICE")]
    pub device: Option<String>,
}

impl DeviceArgs {
    /// The device named (logged).
    pub fn choose(&self) -> anyhow::Result<Device> {
        let device = egopat3d_runtime::device::choose(self.device.as_deref())?;
        tracing::info!("device: {device:?}");
        Ok(device)
    }
}

/// Runs `body` as this process's rank of its job: alone, or one of the processes `mpirun` /
/// `srun` started (the `mpi` feature). An error on one rank stops the whole job.
pub fn in_world(body: impl FnOnce(&Arc<World>) -> anyhow::Result<()>) -> anyhow::Result<()> {
    // One thread holds the job's world; under `mpi` its communicator is neither Send nor Sync.
    #[allow(clippy::arc_with_non_send_sync)]
    let world = Arc::new(World::from_env()?);
    let result = body(&world);
    if let Err(error) = &result {
        world.abort_on(&format!("{error:#}"));
    }
    result
}

/// `--foxglove` / `--record`: the live view and the recording of the commands that predict.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ViewArgs {
    /// Publish a live view (camera image with the hand and target drawn, 3D scene, prediction
    /// and robot state) on a Foxglove WebSocket server at this address (e.g. 127.0.0.1:8766);
    /// Foxglove's app opens it as `ws://ADDR`.
    #[arg(long, value_name = "ADDR")]
    pub foxglove: Option<std::net::SocketAddr>,
    /// Record the same channels to this MCAP file (`egopat3d replay FILE` plays it back).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
}

impl ViewArgs {
    /// The view's options (`page`: the browser page's board too; `lossless`: every frame, as a
    /// file is read, rather than skipping when behind, as a live stream needs).
    pub fn options(&self, page: bool, lossless: bool) -> egopat3d_serve::ViewOptions {
        egopat3d_serve::ViewOptions {
            foxglove: self.foxglove,
            record: self.record.clone(),
            page,
            lossless,
        }
    }
}
