//! Study of the K (rate random walk) and N estimators on generated records (issue 6,
//! acceptance 1): `cargo run --release -p mti-filter --example allan_kstudy -- FIRST_SEED COUNT`.
//! Generates COUNT 3-hour records at 100 Hz of white noise plus rate random walk (alternating
//! the simulator's gyroscope and accelerometer levels) from seeds FIRST_SEED.., and prints the
//! mean |relative error| of N and K of the slope fits and of the variance-model fit.

use mti_filter::allan::{
    AllanOptions, analyse_axis,
    terms::{ModelFit, fit_variance_model_terms},
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const FS: f64 = 100.0;

fn white_rrw(seed: u64, len: usize, n: f64, k: f64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (sw, sk) = (n * FS.sqrt(), k / FS.sqrt());
    let mut walk = 0.0;
    (0..len)
        .map(|_| {
            let w: f64 = rng.sample(StandardNormal);
            let r: f64 = rng.sample(StandardNormal);
            let v = 0.3 + walk + sw * w;
            walk += sk * r;
            v
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let first: u64 = args.next().as_deref().unwrap_or("100").parse()?;
    let count: u64 = args.next().as_deref().unwrap_or("10").parse()?;
    let mask: u32 = args.next().as_deref().unwrap_or("15").parse()?;
    let pts: u32 = args.next().as_deref().unwrap_or("10").parse()?;
    let use_terms = [mask & 1 != 0, mask & 2 != 0, mask & 4 != 0, mask & 8 != 0];
    let levels = [(0.03f64.to_radians(), 3.0e-6), (80e-6 * 9.80665, 2.0e-5)];
    let len = 3 * 3600 * 100;
    let mut sums = [0.0f64; 4];
    let mut stats: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for i in 0..count {
        let (n, k) = levels[(i % 2) as usize];
        let y = white_rrw(first + i, len, n, k);
        let a = analyse_axis(
            &y,
            FS,
            &AllanOptions {
                taus: mti_filter::allan::TauSpec::PerDecade(pts),
                terms: mti_filter::allan::TermOptions {
                    model_fit: true,
                    ..Default::default()
                },
                ..AllanOptions::default()
            },
        )?;
        let model = fit_variance_model_terms(
            &a.taus_s,
            &a.adev,
            &a.m,
            len + 1,
            &ModelFit {
                tau_hi: std::env::var("TAU_HI")
                    .ok()
                    .and_then(|s| s.parse().ok())
                    .unwrap_or(f64::INFINITY),
                use_terms,
                gauss_markov: std::env::var("GM").is_ok(),
                ..ModelFit::default()
            },
        );
        let e = |v: Option<f64>, t: f64| v.map_or(1.0, |v| (v - t).abs() / t);
        let row = [
            e(a.n, n),
            e(a.k, k),
            e(model.and_then(|m| m.n()), n),
            e(model.and_then(|m| m.k()), k),
        ];
        let mk = model.and_then(|m| m.k()).unwrap_or(0.0) / k - 1.0;
        stats[(i % 2) as usize].push(mk);
        for (s, r) in sums.iter_mut().zip(row) {
            *s += r;
        }
        if count <= 20 {
            println!(
                "seed {}: slope N {:+.3}% K {:+.1}% | model N {:+.3}% K {:+.1}%  coef {:?}",
                first + i,
                100.0 * (a.n.unwrap_or(0.0) / n - 1.0),
                100.0 * (a.k.unwrap_or(0.0) / k - 1.0),
                100.0 * (model.and_then(|m| m.n()).unwrap_or(0.0) / n - 1.0),
                100.0 * (model.and_then(|m| m.k()).unwrap_or(0.0) / k - 1.0),
                model.map(|m| m.coef)
            );
        }
    }
    for (name, v) in ["gyr", "acc"].iter().zip(&stats) {
        let c = v.len() as f64;
        let mean = v.iter().sum::<f64>() / c;
        let sd = (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / c).sqrt();
        let mabs = v.iter().map(|x| x.abs()).sum::<f64>() / c;
        println!(
            "{name}: model K signed mean {:+.2}% sd {:.2}% mean|err| {:.2}%",
            100.0 * mean,
            100.0 * sd,
            100.0 * mabs
        );
    }
    let c = count as f64;
    println!(
        "mean |err|: slope N {:.3}% K {:.2}% | model N {:.3}% K {:.2}%",
        100.0 * sums[0] / c,
        100.0 * sums[1] / c,
        100.0 * sums[2] / c,
        100.0 * sums[3] / c
    );
    Ok(())
}
