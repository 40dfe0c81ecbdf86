#!/usr/bin/env bash
# Data-parallel training under SLURM as the authors ran it (their train.SBATCH): 4 nodes x 1 GPU,
# batch 8 per GPU, one egopat3d process per GPU, gradients summed by MPI before every step.
# Build first, on a node with the cluster's MPI loaded:
#   cargo build --release -p egopat3d --features mpi,wgpu      (or mpi,cuda)
# then: sbatch scripts/slurm/train.sbatch DATA_DIR RUN_DIR [more egopat3d train flags]
# Resubmitting the same command continues the job from its newest checkpoint (--resume).
#SBATCH --job-name=egopat3d-train
#SBATCH --nodes=4
#SBATCH --ntasks-per-node=1
#SBATCH --gpus-per-node=1
#SBATCH --cpus-per-task=8
#SBATCH --time=48:00:00
#SBATCH --output=%x-%j.out
set -euo pipefail

data="${1:?usage: sbatch train.sbatch DATA_DIR RUN_DIR [flags]}"
run="${2:?usage: sbatch train.sbatch DATA_DIR RUN_DIR [flags]}"
shift 2
bin="${EGOPAT3D_BIN:-target/release/egopat3d}"

# One task per node, each on its node's GPU (device 0 of what SLURM gives the task). The run
# folder must be on a file system every node sees: rank 0 writes it, every rank reads it on
# --resume.
srun --mpi="${SLURM_MPI_TYPE:-pmix}" "$bin" train \
  --preset egopat3dv2 \
  --rgb "$data/RGB_dataset.hdf5" --annotations "$data/annotation_transformation.hdf5" \
  --device "${EGOPAT3D_DEVICE:-wgpu:0}" \
  --set train.batch_size=8 \
  --out "$run" --resume "$@"
