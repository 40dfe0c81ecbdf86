//! The processes of a job: one alone, or the ranks of an MPI job that `mpirun` or `srun` launched
//! (the `mpi` cargo feature, over the system's MPI through the `mpi` crate): who this process is,
//! the sums across ranks, and rank 0 as the one that writes.

use crate::error::{Result, RuntimeError};

/// Variables by which launchers announce the job's number of processes: Open MPI's `mpirun`,
/// MPICH/PMI launchers (also `srun --mpi=pmi2`) and SLURM's `srun` job steps.
const SIZE_VARS: [&str; 3] = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "SLURM_STEP_NUM_TASKS"];

/// The number of processes a launcher says this job has, and the variable that says it
/// (`None` for a process started on its own).
pub fn launched_size(
    var: impl Fn(&str) -> Option<String>,
) -> Result<Option<(usize, &'static str)>> {
    for name in SIZE_VARS {
        if let Some(value) = var(name) {
            let size = value.trim().parse::<usize>().map_err(|_| {
                distributed(format!("{name}={value:?} is not a number of processes"))
            })?;
            return Ok((size > 1).then_some((size, name)));
        }
    }
    Ok(None)
}

fn distributed(message: String) -> RuntimeError {
    RuntimeError::Distributed { message }
}

/// The numbers ranks can sum (f32 gradients, f64 figures).
#[cfg(feature = "mpi")]
pub trait Summable: Copy + mpi::datatype::Equivalence {}
/// The numbers ranks can sum (f32 gradients, f64 figures).
#[cfg(not(feature = "mpi"))]
pub trait Summable: Copy {}
impl Summable for f32 {}
impl Summable for f64 {}

/// This process's place in its job.
pub struct World {
    rank: usize,
    size: usize,
    #[cfg(feature = "mpi")]
    mpi: Option<Mpi>,
}

#[cfg(feature = "mpi")]
struct Mpi {
    // Dropped last: finalizes MPI.
    _universe: mpi::environment::Universe,
    world: mpi::topology::SimpleCommunicator,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The same on every rank: option structs holding it hash alike across the job.
        write!(f, "World({} processes)", self.size)
    }
}

impl Default for World {
    fn default() -> Self {
        Self::single()
    }
}

impl World {
    /// A process alone.
    pub fn single() -> Self {
        Self {
            rank: 0,
            size: 1,
            #[cfg(feature = "mpi")]
            mpi: None,
        }
    }

    /// The job this process was launched into: MPI when a launcher started several processes
    /// (an error naming the feature when this binary was built without `mpi`), else alone.
    pub fn from_env() -> Result<Self> {
        let Some((size, var)) = launched_size(|name| std::env::var(name).ok())? else {
            return Ok(Self::single());
        };
        Self::mpi(size, var)
    }

    #[cfg(not(feature = "mpi"))]
    fn mpi(size: usize, var: &str) -> Result<Self> {
        Err(distributed(format!(
            "launched as one of {size} processes ({var}={size}) but this binary was built \
             without the `mpi` feature; rebuild with `--features mpi` (it needs an MPI such as \
             Debian's libopenmpi-dev), or run one process"
        )))
    }

    #[cfg(feature = "mpi")]
    fn mpi(size: usize, var: &str) -> Result<Self> {
        use mpi::topology::Communicator;
        let universe = mpi::initialize()
            .ok_or_else(|| distributed("MPI was initialized twice in this process".into()))?;
        let world = universe.world();
        let (rank, got) = (world.rank() as usize, world.size() as usize);
        if got != size {
            return Err(distributed(format!(
                "{var} says {size} processes but MPI's world has {got}: was this binary built \
                 against another MPI than the launcher's?"
            )));
        }
        Ok(Self {
            rank,
            size,
            mpi: Some(Mpi {
                _universe: universe,
                world,
            }),
        })
    }

    /// This process's rank (0 alone).
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// The number of processes (1 alone).
    pub fn size(&self) -> usize {
        self.size
    }

    /// Whether this process writes the job's files (rank 0).
    pub fn is_root(&self) -> bool {
        self.rank == 0
    }

    /// Whether item `k` of a list shared among the ranks is this rank's (every `size`-th from
    /// its rank: the ranks' shares differ by at most one item).
    pub fn owns(&self, k: usize) -> bool {
        k % self.size == self.rank
    }

    /// Waits until every rank has come here.
    pub fn barrier(&self) {
        self.sum(&mut [0.0f64]);
    }

    /// `values` summed element-wise across ranks, in place (all ranks get the sums).
    pub fn sum<T: Summable>(&self, values: &mut [T]) {
        #[cfg(feature = "mpi")]
        if let Some(m) = &self.mpi {
            use mpi::collective::{CommunicatorCollectives, SystemOperation};
            let local = values.to_vec();
            m.world
                .all_reduce_into(&local[..], values, SystemOperation::sum());
        }
        let _ = values;
    }

    /// Fails on every rank unless all ranks hold the same `hash` of `what` (e.g. the config),
    /// naming the ranks that differ from rank 0.
    pub fn check_same(&self, what: &str, hash: u64) -> Result<()> {
        let all = self.gather(hash);
        let differ: Vec<String> = all
            .iter()
            .enumerate()
            .filter(|(_, h)| **h != all[0])
            .map(|(r, _)| r.to_string())
            .collect();
        if differ.is_empty() {
            return Ok(());
        }
        Err(distributed(format!(
            "ranks {} have another {what} than rank 0 (hash {:016x}); every rank must be \
             started with the same flags and files",
            differ.join(", "),
            all[0]
        )))
    }

    /// Every rank's `value`, by rank.
    fn gather(&self, value: u64) -> Vec<u64> {
        #[cfg(feature = "mpi")]
        if let Some(m) = &self.mpi {
            use mpi::collective::CommunicatorCollectives;
            let mut all = vec![0u64; self.size];
            m.world.all_gather_into(&value, &mut all[..]);
            return all;
        }
        vec![value]
    }

    /// Ends the whole job after `error` on this rank (the others would wait for it forever):
    /// prints it with the rank and aborts through MPI. Alone, it only returns.
    pub fn abort_on(&self, error: &dyn std::fmt::Display) {
        #[cfg(feature = "mpi")]
        if let Some(m) = &self.mpi {
            use mpi::topology::Communicator;
            eprintln!(
                "error on rank {} of {}: {error}; stopping the job (the last checkpoint is intact)",
                self.rank, self.size
            );
            m.world.abort(1);
        }
        let _ = error;
    }
}

/// FNV-1a of `bytes`: a stable hash for comparing what ranks were started with.
pub fn fingerprint(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let pairs: Vec<(String, String)> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |name| {
            pairs
                .iter()
                .find(|(k, _)| k == name)
                .map(|(_, v)| v.clone())
        }
    }

    #[test]
    fn launchers_are_recognised_by_their_variables() {
        assert_eq!(launched_size(env(&[])).unwrap(), None);
        assert_eq!(
            launched_size(env(&[("OMPI_COMM_WORLD_SIZE", "4")])).unwrap(),
            Some((4, "OMPI_COMM_WORLD_SIZE"))
        );
        assert_eq!(
            launched_size(env(&[("SLURM_STEP_NUM_TASKS", "2")])).unwrap(),
            Some((2, "SLURM_STEP_NUM_TASKS"))
        );
        // One process of a launcher is a process alone.
        assert_eq!(launched_size(env(&[("PMI_SIZE", "1")])).unwrap(), None);
        let bad = launched_size(env(&[("PMI_SIZE", "two")])).unwrap_err();
        assert!(bad.to_string().contains("PMI_SIZE"), "{bad}");
    }

    #[test]
    fn a_process_alone_is_rank_zero_and_sums_are_its_own() {
        let world = World::single();
        assert!(world.is_root() && world.size() == 1);
        let mut v = [1.5, -2.0];
        world.sum(&mut v);
        assert_eq!(v, [1.5, -2.0]);
        world.check_same("config", fingerprint(b"x")).unwrap();
        assert_ne!(fingerprint(b"a"), fingerprint(b"b"));
    }

    #[test]
    fn a_list_is_shared_round_robin_and_every_item_has_one_rank() {
        let rank = |rank| World {
            rank,
            size: 3,
            #[cfg(feature = "mpi")]
            mpi: None,
        };
        let shares: Vec<Vec<usize>> = (0..3)
            .map(|r| (0..7).filter(|&k| rank(r).owns(k)).collect())
            .collect();
        assert_eq!(shares, [vec![0, 3, 6], vec![1, 4], vec![2, 5]]);
        assert!((0..7).all(|k| World::single().owns(k)));
    }

    #[cfg(not(feature = "mpi"))]
    #[test]
    fn a_launched_job_without_the_feature_is_refused() {
        let error = World::mpi(2, "OMPI_COMM_WORLD_SIZE")
            .unwrap_err()
            .to_string();
        assert!(error.contains("`mpi` feature"), "{error}");
    }
}
