//! Study of the K (rate random walk) and N estimators on generated records (issue 6,
//! acceptances 1 and 6):
//! `cargo run --release -p mti-filter --example allan_kstudy -- FIRST_SEED COUNT [MASK [PPD]]`.
//!
//! Generates COUNT records at 100 Hz of white noise plus rate random walk, alternating the
//! simulator's gyroscope and accelerometer levels, from seeds FIRST_SEED.., analyses them
//! (`analyse_axis`, default options but PPD τ per decade, default 10) and prints the mean
//! |relative error| of N and K of the analysis, and of a variance-model fit with the power-law
//! terms of MASK (bits c₋₂, c₋₁, c₀, c₁; default 15, all), per level for the latter.
//!
//! Environment: `HOURS` the records' length (default 3); `SIM_GM=1` adds the simulator's 60 s
//! Gauss–Markov bias (18 °/h, 40 µg) and prints how the model's Gauss–Markov term and the
//! curve's reading recover it; `NO_GM=1` leaves the Gauss–Markov term out of the study's model
//! fit; `TAU_HI` its longest τ, s; `ML=1` also runs the exact maximum likelihood of K on the
//! samples ([`ml_k`], the reference) and prints the Cramér–Rao bound; `PRINT_T=1` (with `SIM_GM=1`) lists every model's T; `TIME_FIT=1` times the
//! model fit; `DUMP=path` appends each record's curve, the analysis' K and the ML K as JSON
//! lines.
//!
//! The results (`-- 2000 200`, with `ML=1`, and `SIM_GM=1 … -- 8000 100`) are in
//! `EVALUATION.md` (§ Allan deviation).

use mti_filter::allan::{
    AllanOptions, analyse_axis,
    bounds::k_sd_ln_bound,
    terms::{ModelFit, fit_variance_model_terms},
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const FS: f64 = 100.0;

#[path = "../tests/support/records.rs"]
mod records;

/// White noise of density `n` plus rate random walk `k`, `len` samples at [`FS`].
fn white_rrw(seed: u64, len: usize, n: f64, k: f64) -> Vec<f64> {
    records::white_rrw_ramp(seed, len, FS, n, k, 0.0)
}

/// [`white_rrw`] plus the simulator's Gauss–Markov bias (`sim/src/noise.rs`): instability
/// `b` (its Allan deviation peaks at 0.664·b), correlation time `tc` s.
fn with_gauss_markov(seed: u64, mut y: Vec<f64>, b: f64, tc: f64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x005e_ed0f_b1a5);
    let sd = 0.664 * b / 0.6175;
    let phi = (-1.0 / (FS * tc)).exp();
    let drive = sd * (1.0 - phi * phi).sqrt();
    let mut gm = sd * rng.sample::<f64, _>(StandardNormal);
    for v in &mut y {
        *v += gm;
        gm = phi * gm + drive * rng.sample::<f64, _>(StandardNormal);
    }
    y
}

/// The reference the ADEV-based estimators are measured against: the exact Gaussian maximum
/// likelihood of K from the 1-s block means z_k, taken as a local level model (z_k = μ_k + ε_k,
/// Var ε = N², μ_{k+1} = μ_k + η_k, Var η = K²; the block mean of the walk differs from a walk
/// by a part ~K²/N² of the white noise, negligible), the likelihood evaluated by a Kalman
/// filter with the scale profiled out, maximised over q = K²/N² by golden section on ln q; and
/// the Cramér–Rao bound on sd(ln K) at the true (N, K) ([`k_sd_ln_bound`]). Returns (K̂, bound).
fn ml_k(y: &[f64], n: f64, k: f64) -> (f64, f64) {
    let blk = FS as usize;
    let z: Vec<f64> = y
        .chunks_exact(blk)
        .map(|c| c.iter().sum::<f64>() / blk as f64)
        .collect();
    let len = z.len() - 1;
    let bound = k_sd_ln_bound(n, k, z.len() as f64).unwrap_or(f64::NAN);
    // profiled log-likelihood of q (ε variance 1, η variance q, scale σ² estimated)
    let loglik = |lq: f64| -> f64 {
        let q = lq.exp();
        let (mut mu, mut p) = (z[0], 1.0); // the first point initialises the level
        let (mut ss, mut sl) = (0.0, 0.0);
        for &zk in &z[1..] {
            p += q;
            let f = p + 1.0;
            let v = zk - mu;
            ss += v * v / f;
            sl += f.ln();
            let g = p / f;
            mu += g * v;
            p *= 1.0 - g;
        }
        let m = len as f64;
        -0.5 * m * (ss / m).ln() - 0.5 * sl
    };
    let (mut lo, mut hi) = (-40.0f64, 0.0f64);
    let gr = (5f64.sqrt() - 1.0) / 2.0;
    let (mut x1, mut x2) = (hi - gr * (hi - lo), lo + gr * (hi - lo));
    let (mut f1, mut f2) = (loglik(x1), loglik(x2));
    for _ in 0..80 {
        if f1 > f2 {
            hi = x2;
            (x2, f2) = (x1, f1);
            x1 = hi - gr * (hi - lo);
            f1 = loglik(x1);
        } else {
            lo = x1;
            (x1, f1) = (x2, f2);
            x2 = lo + gr * (hi - lo);
            f2 = loglik(x2);
        }
    }
    // K² = q·σ², σ² the profiled ε variance at the optimum
    let lq = 0.5 * (lo + hi);
    let q = lq.exp();
    let (mut mu, mut p, mut ss) = (z[0], 1.0, 0.0);
    for &zk in &z[1..] {
        p += q;
        let f = p + 1.0;
        let v = zk - mu;
        ss += v * v / f;
        let g = p / f;
        mu += g * v;
        p *= 1.0 - g;
    }
    let sigma2 = ss / len as f64;
    ((q * sigma2).sqrt(), bound)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let first: u64 = args.next().as_deref().unwrap_or("100").parse()?;
    let count: u64 = args.next().as_deref().unwrap_or("10").parse()?;
    let mask: u32 = args.next().as_deref().unwrap_or("15").parse()?;
    let pts: u32 = args.next().as_deref().unwrap_or("10").parse()?;
    let use_terms = [mask & 1 != 0, mask & 2 != 0, mask & 4 != 0, mask & 8 != 0];
    let levels = [(0.03f64.to_radians(), 3.0e-6), (80e-6 * 9.80665, 2.0e-5)];
    // SIM_GM=1: add the simulator's 60 s Gauss–Markov bias at its levels (18 °/h, 40 µg);
    // HOURS: the records' length (default 3)
    let sim_gm = std::env::var("SIM_GM").is_ok();
    let bias = [(18.0f64 / 3600.0).to_radians(), 40e-6 * 9.80665];
    let hours: f64 = std::env::var("HOURS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3.0);
    let len = (hours * 3600.0 * FS) as usize;
    let mut sums = [0.0f64; 4];
    let mut stats: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    #[allow(clippy::type_complexity)]
    let mut gm_stats: [Vec<(Option<(f64, f64)>, f64, f64)>; 2] = [Vec::new(), Vec::new()];
    let mut ml_ref: [Vec<(f64, f64)>; 2] = [Vec::new(), Vec::new()];
    for i in 0..count {
        let (n, k) = levels[(i % 2) as usize];
        let mut y = white_rrw(first + i, len, n, k);
        if sim_gm {
            y = with_gauss_markov(first + i, y, bias[(i % 2) as usize], 60.0);
        }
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
                gauss_markov: std::env::var("NO_GM").is_err(),
                ..ModelFit::default()
            },
        );
        if std::env::var("TIME_FIT").is_ok() {
            for gm in [false, true] {
                let t0 = std::time::Instant::now();
                for _ in 0..20 {
                    std::hint::black_box(fit_variance_model_terms(
                        &a.taus_s,
                        &a.adev,
                        &a.m,
                        len + 1,
                        &ModelFit {
                            gauss_markov: gm,
                            ..ModelFit::default()
                        },
                    ));
                }
                println!(
                    "model fit (gauss_markov {gm}): {:.3} ms",
                    t0.elapsed().as_secs_f64() * 1e3 / 20.0
                );
            }
        }
        let e = |v: Option<f64>, t: f64| v.map_or(1.0, |v| (v - t).abs() / t);
        let row = [
            e(a.n, n),
            e(a.k, k),
            e(model.and_then(|m| m.n()), n),
            e(model.and_then(|m| m.k()), k),
        ];
        let mk = model.and_then(|m| m.k()).unwrap_or(0.0) / k - 1.0;
        stats[(i % 2) as usize].push(mk);
        if sim_gm {
            let gm = a.terms.model.and_then(|m| m.gauss_markov);
            let b_true = bias[(i % 2) as usize];
            gm_stats[(i % 2) as usize].push((
                gm.map(|(v, t)| (v.sqrt() * 0.6175 / 0.664 / b_true, t)),
                a.b.map_or(f64::NAN, |b| b / b_true),
                a.b_tau_s.map_or(f64::NAN, |t| t / 1.89),
            ));
        }
        if let Ok(path) = std::env::var("DUMP") {
            use std::io::Write as _;
            let kml = ml_k(&y, n, k).0;
            let mut f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)?;
            writeln!(
                f,
                "{}",
                serde_json::json!({"level": i % 2, "n": n, "k": k, "taus": a.taus_s, "m": a.m,
                    "adev": a.adev, "ml_k": kml, "fit_k": a.k, "samples": len})
            )?;
        }
        if std::env::var("ML").is_ok() {
            let (kw, bound) = ml_k(&y, n, k);
            ml_ref[(i % 2) as usize].push((kw / k - 1.0, bound));
            if count <= 20 {
                println!("  ML K {:+.1}%", 100.0 * (kw / k - 1.0));
            }
        }
        for (s, r) in sums.iter_mut().zip(row) {
            *s += r;
        }
        if count <= 20 {
            println!(
                "seed {}: analysis N {:+.3}% K {:+.1}% | model N {:+.3}% K {:+.1}%  coef {:?} GM {:?}",
                first + i,
                100.0 * (a.n.unwrap_or(0.0) / n - 1.0),
                100.0 * (a.k.unwrap_or(0.0) / k - 1.0),
                100.0 * (model.and_then(|m| m.n()).unwrap_or(0.0) / n - 1.0),
                100.0 * (model.and_then(|m| m.k()).unwrap_or(0.0) / k - 1.0),
                model.map(|m| m.coef),
                model.and_then(|m| m.gauss_markov)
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
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            f64::NAN
        } else {
            v[v.len() / 2]
        }
    };
    for (name, v) in ["gyr", "acc"].iter().zip(&gm_stats) {
        if v.is_empty() {
            continue;
        }
        let with: Vec<(f64, f64)> = v.iter().filter_map(|x| x.0).collect();
        let mae = |it: &mut dyn Iterator<Item = f64>| {
            let e: Vec<f64> = it.map(|r| (r - 1.0).abs()).collect();
            100.0 * e.iter().sum::<f64>() / e.len().max(1) as f64
        };
        println!(
            "{name}: Gauss–Markov term in {}/{} models: B/B_true median {:.2} (mean|err| {:.1}%), T median {:.0} s | curve B/B_true median {:.2} (mean|err| {:.1}%), B_tau/1.89 median {:.0} s",
            with.len(),
            v.len(),
            median(with.iter().map(|x| x.0).collect()),
            mae(&mut with.iter().map(|x| x.0)),
            median(with.iter().map(|x| x.1).collect()),
            median(v.iter().map(|x| x.1).collect()),
            mae(&mut v.iter().map(|x| x.1)),
            median(v.iter().map(|x| x.2).collect()),
        );
        if std::env::var("PRINT_T").is_ok() {
            let all: Vec<String> = with.iter().map(|x| format!("{:.2}", x.1)).collect();
            println!("{name}: model T values: {}", all.join(" "));
        }
        let mut ts: Vec<f64> = with.iter().map(|x| x.1).collect();
        ts.sort_by(f64::total_cmp);
        if !ts.is_empty() {
            let q = |p: f64| ts[((ts.len() - 1) as f64 * p).round() as usize];
            println!(
                "{name}: model T quantiles 10/25/50/75/90 %: {:.0} {:.0} {:.0} {:.0} {:.0} s, mean |ln(T/60 s)| {:.1} %",
                q(0.1),
                q(0.25),
                q(0.5),
                q(0.75),
                q(0.9),
                100.0 * ts.iter().map(|t| (t / 60.0).ln().abs()).sum::<f64>() / ts.len() as f64
            );
        }
    }
    for (name, v) in ["gyr", "acc"].iter().zip(&ml_ref) {
        if v.is_empty() {
            continue;
        }
        let c = v.len() as f64;
        let mean = v.iter().map(|x| x.0).sum::<f64>() / c;
        let sd = (v.iter().map(|x| (x.0 - mean).powi(2)).sum::<f64>() / c).sqrt();
        let mabs = v.iter().map(|x| x.0.abs()).sum::<f64>() / c;
        println!(
            "{name}: exact ML K signed mean {:+.2}% sd {:.2}% mean|err| {:.2}%; Cramér–Rao sd(ln K) {:.2}% (mean|err| ≥ ~{:.2}%)",
            100.0 * mean,
            100.0 * sd,
            100.0 * mabs,
            100.0 * v[0].1,
            100.0 * v[0].1 * (2.0 / std::f64::consts::PI).sqrt()
        );
    }
    let c = count as f64;
    println!(
        "mean |err|: analysis N {:.3}% K {:.2}% | model N {:.3}% K {:.2}%",
        100.0 * sums[0] / c,
        100.0 * sums[1] / c,
        100.0 * sums[2] / c,
        100.0 * sums[3] / c
    );
    Ok(())
}
