//! Seed derivation: every random stream of an experiment comes from the master seed by a fixed
//! rule, so one method's draws never shift another's and results do not depend on the order or
//! number of threads.
//!
//! Rule: `seed(master, trial, stream) = splitmix64(splitmix64(master ⊕ splitmix64(trial)) ⊕ stream)`,
//! and each stream is a `ChaCha8Rng` seeded with it. The streams of a trial are shared by every
//! method (common random numbers): the terrain, the start, the execution noise, the
//! localisation noise and the observation noise.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The random streams of one trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// Terrain centres and weights.
    Terrain = 1,
    /// Start position.
    Start = 2,
    /// Execution noise at each target.
    Execution = 3,
    /// Localisation errors.
    Localisation = 4,
    /// Observation noise (and the simulated IMU).
    Observation = 5,
    /// The planner's own randomness (candidate sets, learning restarts).
    Planner = 6,
}

/// SplitMix64 (Steele, Lea, Flood 2014): a bijective 64-bit mixer.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of `stream` in `trial` under `master`.
pub fn stream_seed(master: u64, trial: usize, stream: Stream) -> u64 {
    splitmix64(splitmix64(master ^ splitmix64(trial as u64)) ^ stream as u64)
}

/// The RNG of `stream` in `trial` under `master`.
pub fn rng(master: u64, trial: usize, stream: Stream) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(stream_seed(master, trial, stream))
}
