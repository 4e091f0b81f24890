//! Generated static records of known noise terms, shared by the Allan tests and the K study
//! (`examples/allan_kstudy.rs` includes this file).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// White noise of density `n` (u/√Hz) plus rate random walk `k` (u/√s) plus a rate ramp
/// `ramp` (u/s) on a constant 0.3 u, `len` samples at `fs` Hz, from `seed`. The same seed
/// gives the same noise whatever the ramp.
pub(crate) fn white_rrw_ramp(
    seed: u64,
    len: usize,
    fs: f64,
    n: f64,
    k: f64,
    ramp: f64,
) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (sw, sk) = (n * fs.sqrt(), k / fs.sqrt());
    let mut walk = 0.0;
    (0..len)
        .map(|i| {
            let w: f64 = rng.sample(StandardNormal);
            let r: f64 = rng.sample(StandardNormal);
            let v = 0.3 + walk + sw * w + ramp * i as f64 / fs;
            walk += sk * r;
            v
        })
        .collect()
}
