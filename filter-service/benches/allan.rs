//! Issue 6, acceptance 4: the compute of `mti allan` on an hour of 100 Hz 6-axis data.
//!
//! `cargo bench -p mti-filter --bench allan` generates six axes of 360 000 samples (white
//! noise plus rate random walk at the simulator's levels), then times, as the median of 15
//! runs and their minimum: the bare curves (10 τ per decade, m = 1 … N/2: the work
//! `allantools.oadev` does) on one thread, and the full analysis of `mti allan` (curves,
//! confidence intervals, noise terms) on one thread and on all cores. Reading the file is not included. Prints ms and
//! exits non-zero if the full analysis on all cores takes 100 ms or more at its fastest run.
//! `filter-service/scripts/allan_bench.py` times allantools on the same taus.

use mti_filter::allan::{AllanOptions, TauSpec, analyse_axes, oadev};
use std::time::Instant;

const FS: f64 = 100.0;
const LEN: usize = 3600 * 100;

#[path = "../tests/support/records.rs"]
mod records;

/// An hour of white noise of density `n` plus rate random walk `k` at [`FS`].
fn axis(seed: u64, n: f64, k: f64) -> Vec<f64> {
    records::white_rrw_ramp(seed, LEN, FS, n, k, 0.0)
}

/// (median, min) of 15 timed runs after a warm-up, ms. The minimum is the compute time least
/// disturbed by other load on the machine.
fn time_ms(mut f: impl FnMut()) -> (f64, f64) {
    f(); // warm-up
    let mut t: Vec<f64> = (0..15)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], t[0])
}

fn main() {
    let axes: Vec<Vec<f64>> = (0..6)
        .map(|i| {
            if i < 3 {
                axis(i, 0.03f64.to_radians(), 3e-6)
            } else {
                axis(i, 80e-6 * 9.80665, 2e-5)
            }
        })
        .collect();
    let refs: Vec<&[f64]> = axes.iter().map(Vec::as_slice).collect();
    let opt = AllanOptions::default();
    let curves = time_ms(|| {
        for y in &refs {
            std::hint::black_box(oadev(y, FS, &TauSpec::PerDecade(10)).ok());
        }
    });
    let one = time_ms(|| {
        std::hint::black_box(analyse_axes(&refs, FS, &opt, 1));
    });
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let all = time_ms(|| {
        std::hint::black_box(analyse_axes(&refs, FS, &opt, 0));
    });
    let taus = oadev(refs[0], FS, &TauSpec::PerDecade(10)).map_or(0, |c| c.taus_s.len());
    println!("allan: 6 axes x {LEN} samples at {FS} Hz, {taus} taus each (median / min of 15)");
    println!(
        "  curves only, 1 thread:     {:8.2} / {:8.2} ms",
        curves.0, curves.1
    );
    println!(
        "  full analysis, 1 thread:   {:8.2} / {:8.2} ms",
        one.0, one.1
    );
    println!(
        "  full analysis, {threads} threads:  {:8.2} / {:8.2} ms",
        all.0, all.1
    );
    if all.1 >= 100.0 {
        eprintln!("acceptance 4: {:.1} ms is not under 100 ms", all.1);
        std::process::exit(1);
    }
}
