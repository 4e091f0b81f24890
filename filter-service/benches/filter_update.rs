//! Cost of one 6-axis update per algorithm, against a plain fixed-gain scalar update of the
//! same six axes measured in the same run. `cargo bench -p mti-filter --bench filter_update`
//! (release profile); prints ns per 6-axis update, best of several passes.

use mti_filter::config::FilterConfig;
use mti_filter::filters::{ImuFilter, Msharkf, StepInput, StepOutput, build};
use mti_schemas::Algorithm;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::hint::black_box;
use std::time::Instant;

const SAMPLES: usize = 200_000;
const PASSES: usize = 7;

/// A static MTi-10-like stream at 100 Hz with white noise.
fn stream() -> Vec<StepInput> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let c = FilterConfig::default();
    let (sg, sa) = (c.gyr.noise_density * 10.0, c.acc.noise_density * 10.0);
    let mut n = move || rng.sample::<f64, _>(StandardNormal);
    (0..SAMPLES)
        .map(|_| StepInput {
            dt_s: 0.01,
            missed: 0,
            gyr: [0.01 + sg * n(), -0.02 + sg * n(), 0.03 + sg * n()],
            acc: [0.05 + sa * n(), -0.1 + sa * n(), 9.81 + sa * n()],
        })
        .collect()
}

/// Best ns per update over [`PASSES`] passes of `f` over the stream.
fn time(inputs: &[StepInput], mut f: impl FnMut(&StepInput, &mut StepOutput)) -> f64 {
    let mut out = StepOutput::default();
    let mut best = f64::INFINITY;
    for _ in 0..PASSES {
        let t0 = Instant::now();
        for input in inputs {
            f(black_box(input), &mut out);
            black_box(&out);
        }
        best = best.min(t0.elapsed().as_nanos() as f64 / inputs.len() as f64);
    }
    best
}

/// The baseline: y ← y + k (z − y) on six axes, fixed k, written like a filter output.
fn fixed_gain(state: &mut [f64; 6], input: &StepInput, out: &mut StepOutput) {
    const K: f64 = 0.02;
    for i in 0..3 {
        state[i] += K * (input.gyr[i] - state[i]);
        state[i + 3] += K * (input.acc[i] - state[i + 3]);
    }
    out.gyr.copy_from_slice(&state[..3]);
    out.acc.copy_from_slice(&state[3..]);
}

fn main() {
    let inputs = stream();
    let mut base = [0.0; 6];
    let baseline = time(&inputs, |i, o| fixed_gain(&mut base, i, o));
    println!(
        "{:<24} {:>8.1} ns/update",
        "fixed-gain scalar (base)", baseline
    );
    for alg in Algorithm::ALL {
        let cfg = FilterConfig {
            algorithm: alg,
            ..FilterConfig::default()
        };
        let mut f = build(&cfg, 100.0).expect("build");
        let mut out = StepOutput::default();
        f.init(&inputs[0].gyr, &inputs[0].acc, &mut out);
        let ns = time(&inputs, |i, o| f.step(i, o));
        println!(
            "{:<24} {:>8.1} ns/update  ({:.1}x base)",
            format!("{alg} (dyn)"),
            ns,
            ns / baseline
        );
    }
    let cfg = FilterConfig::default();
    let mut f = Msharkf::new(&cfg, 100.0).expect("build");
    let mut out = StepOutput::default();
    f.init(&inputs[0].gyr, &inputs[0].acc, &mut out);
    let ns = time(&inputs, |i, o| f.step(i, o));
    println!(
        "{:<24} {:>8.1} ns/update  ({:.1}x base)",
        "msharkf (concrete)",
        ns,
        ns / baseline
    );
    let mut opts = FilterConfig::default();
    for t in [&mut opts.gyr, &mut opts.acc] {
        t.adapt_q = true;
        t.estimate_means = true;
    }
    let mut f = Msharkf::new(&opts, 100.0).expect("build");
    f.init(&inputs[0].gyr, &inputs[0].acc, &mut out);
    let ns = time(&inputs, |i, o| f.step(i, o));
    println!(
        "{:<24} {:>8.1} ns/update  ({:.1}x base)",
        "msharkf adapt_q+means",
        ns,
        ns / baseline
    );
    println!("budget: msharkf < 200 ns per 6-axis update");
}
