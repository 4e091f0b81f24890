//! Prints the Allan analysis of a text file of rate samples, for the cross-check against
//! `allantools` (`filter-service/scripts/allan_crosscheck.py`).
//!
//! `cargo run -p mti-filter --example allan_dump -- IN.txt`: IN.txt has the sample rate (Hz)
//! on its first line, the averaging times (s, space-separated) on its second, then one sample
//! per line. Prints, per τ kept: `tau_s m adev ci_low ci_high edf alpha`, then lines
//! `N …`, `B …`, `B_tau_s …`, `K …`, and `time_s …` (the analysis' wall time).

use mti_filter::allan::{AllanOptions, TauSpec, analyse_axis};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: allan_dump IN.txt")?;
    let text = std::fs::read_to_string(&path)?;
    let mut lines = text.lines();
    let fs: f64 = lines.next().ok_or("no rate line")?.trim().parse()?;
    let taus: Vec<f64> = lines
        .next()
        .ok_or("no taus line")?
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    let y: Vec<f64> = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.trim().parse())
        .collect::<Result<_, _>>()?;
    let options = AllanOptions {
        taus: TauSpec::Taus(taus),
        ..AllanOptions::default()
    };
    let t0 = Instant::now();
    let a = analyse_axis(&y, fs, &options)?;
    let dt = t0.elapsed().as_secs_f64();
    for i in 0..a.taus_s.len() {
        println!(
            "{:e} {} {:e} {:e} {:e} {:e} {}",
            a.taus_s[i], a.m[i], a.adev[i], a.ci_low[i], a.ci_high[i], a.edf[i], a.alpha[i]
        );
    }
    let opt = |v: Option<f64>| v.map_or("nan".to_string(), |x| format!("{x:e}"));
    println!("N {}", opt(a.n));
    println!("B {}", opt(a.b));
    println!("B_tau_s {}", opt(a.b_tau_s));
    println!("K {}", opt(a.k));
    println!("time_s {dt:e}");
    Ok(())
}
