//! The rate ramp R ([`mti_filter::allan::trend`]): a drift in a static record (a warm-up) is
//! read as rate random walk unless it is removed, and removing it (`detrend`) gives K back at
//! the cost of a little of the random walk's own low-frequency part. Ten 3-hour records at
//! 100 Hz at the simulator's accelerometer levels (where 3 hours pin K to ≈ 6 %), seeds
//! 300..310 as in `allan_acceptance.rs`, each analysed as generated, detrended, and with a
//! ramp of 20 times the slope the random walk leaves by chance added, both ways.

use mti_filter::allan::trend::chance_slope_sd;
use mti_filter::allan::{AllanOptions, AxisAllan, analyse_axis};

mod support {
    pub(crate) mod records;
}

const FS: f64 = 100.0;
const LEN: usize = 3 * 3600 * 100;
/// The simulator's accelerometer levels: N m/s²/√Hz, K m/s²/√s.
const N: f64 = 80e-6 * 9.80665;
const K: f64 = 2.0e-5;

/// White noise of density `N` plus rate random walk `K`, plus a ramp of `ramp` u/s.
fn record(seed: u64, ramp: f64) -> Vec<f64> {
    support::records::white_rrw_ramp(seed, LEN, FS, N, K, ramp)
}

/// Per record: (pure, pure detrended, ramped, ramped detrended), on two threads.
fn results(ramp: f64) -> Vec<[AxisAllan; 4]> {
    let detrend = AllanOptions {
        detrend: true,
        ..AllanOptions::default()
    };
    let plain = AllanOptions::default();
    let one = |i: usize| {
        let seed = 300 + i as u64;
        let pure = record(seed, 0.0);
        let ramped = record(seed, ramp);
        let go = |y: &[f64], o: &AllanOptions| analyse_axis(y, FS, o).expect("analysis");
        [
            go(&pure, &plain),
            go(&pure, &detrend),
            go(&ramped, &plain),
            go(&ramped, &detrend),
        ]
    };
    std::thread::scope(|s| {
        let h: Vec<_> = (0..2)
            .map(|t| s.spawn(move || (t..10).step_by(2).map(|i| (i, one(i))).collect::<Vec<_>>()))
            .collect();
        let mut all: Vec<(usize, [AxisAllan; 4])> = h
            .into_iter()
            .flat_map(|h| h.join().expect("worker"))
            .collect();
        all.sort_by_key(|(i, _)| *i);
        all.into_iter().map(|(_, v)| v).collect()
    })
}

fn mean_k_error(res: &[[AxisAllan; 4]], which: usize) -> f64 {
    res.iter()
        .map(|r| r[which].k.map_or(f64::INFINITY, |k| (k - K).abs() / K))
        .sum::<f64>()
        / res.len() as f64
}

#[test]
fn a_ramp_reads_as_rate_random_walk_until_it_is_removed() {
    let duration_s = LEN as f64 / FS;
    let sd = chance_slope_sd(K, duration_s);
    let ramp = 20.0 * sd;
    let res = results(ramp);
    let names = ["as generated", "detrended", "with the ramp", "ramp removed"];
    let errs: Vec<f64> = (0..4).map(|w| mean_k_error(&res, w)).collect();
    for (name, e) in names.iter().zip(&errs) {
        eprintln!("{name}: mean |error| of K {:.2} %", 100.0 * e);
    }
    // what detrending a record without a ramp does to its K (0: K lost)
    let mut ratios: Vec<f64> = res
        .iter()
        .map(|r| match (r[1].k, r[0].k) {
            (Some(d), Some(k)) => d / k,
            _ => 0.0,
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    eprintln!(
        "detrending a record without a ramp scales its K by {ratios:.3?}; ramp {ramp:.3e} m/s³ ({sd:.3e} by chance)"
    );
    for (i, r) in res.iter().enumerate() {
        let got = r[3].r.expect("R");
        eprintln!(
            "  record {i}: R {got:.4e} ({:+.2} σ), K {:?} / {:?} / {:?} / {:?}",
            (got - ramp) / sd,
            r[0].k,
            r[1].k,
            r[2].k,
            r[3].k
        );
        // R is the ramp plus the random walk's chance slope
        assert!(
            (got - ramp).abs() < 4.0 * sd,
            "record {i}: R {got} for {ramp}"
        );
        assert!(r[3].r_removed && !r[2].r_removed);
        // the pure record's R is the chance slope alone
        let pure = r[0].r.expect("R");
        assert!(pure.abs() < 4.0 * sd, "record {i}: pure R {pure}");
        // removing the ramp's line gives what detrending the record without it gives
        match (r[3].k, r[1].k) {
            (Some(a), Some(b)) => assert!((a / b - 1.0).abs() < 1e-9, "record {i}: {a} vs {b}"),
            (a, b) => assert_eq!(a.is_some(), b.is_some(), "record {i}"),
        }
        // N does not notice either way
        for a in r {
            let n = a.n.expect("N");
            assert!((n / N - 1.0).abs() < 0.02, "record {i}: N {n}");
        }
    }
    // the ramp, left in, is read as rate random walk
    assert!(errs[2] > 0.5, "the ramp left K within {}", errs[2]);
    // as generated, the acceptance's 12 %
    assert!(errs[0] < 0.12, "mean |error| of K {}", errs[0]);
    // detrending costs K a little in most records (the random walk's own straight-line
    // part), much in a few whose walk ran straight
    let median = ratios[ratios.len() / 2];
    assert!((0.9..1.0).contains(&median), "median K ratio {median}");
    let close = ratios.iter().filter(|r| (**r - 1.0).abs() < 0.15).count();
    assert!(
        close >= 7,
        "only {close} of 10 records keep K within 15 % when detrended"
    );
}
