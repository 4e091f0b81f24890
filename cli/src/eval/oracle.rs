//! The hindsight oracle: the fixed-gain KF whose process noise q_a was chosen, per sensor, to
//! minimise the RMSE against the truth of the very same data.

use super::{Recording, metrics, run_filter};
use mti_filter::config::FilterConfig;
use mti_schemas::Algorithm;

/// The oracle's choice and its output.
pub(crate) struct Oracle {
    /// The chosen q_a of the gyroscope triad, (rad/s)² per sample.
    pub q_gyr: f64,
    /// The chosen q_a of the accelerometer triad, (m/s²)² per sample.
    pub q_acc: f64,
    /// The oracle KF's output.
    pub output: Vec<[f64; 6]>,
}

fn kf_with(base: &FilterConfig, q_gyr: f64, q_acc: f64) -> FilterConfig {
    let mut c = base.clone();
    c.algorithm = Algorithm::Kf;
    c.gyr.q_a = Some(q_gyr);
    c.acc.q_a = Some(q_acc);
    c
}

/// Searches q_a on a log grid (two decades per step, then refined to 1/8 decade) for both
/// sensors at once (the triads are independent, so one pass scores both).
pub(crate) fn search(rec: &Recording, base: &FilterConfig, mut progress: impl FnMut()) -> Oracle {
    let score = |qg: f64, qa: f64| {
        let out = run_filter(rec, &kf_with(base, qg, qa));
        let r = metrics::rmse(&out, &rec.truth);
        (metrics::mean3(&r[..3]), metrics::mean3(&r[3..]))
    };
    // coarse: 1e-16 … 1e0 in steps of 1 decade
    let mut best_g = (f64::INFINITY, 1e-8);
    let mut best_a = (f64::INFINITY, 1e-8);
    for e in -16..=0 {
        let q = 10f64.powi(e);
        let (g, a) = score(q, q);
        if g < best_g.0 {
            best_g = (g, q);
        }
        if a < best_a.0 {
            best_a = (a, q);
        }
        progress();
    }
    // refine: ±1 decade in 1/8-decade steps around each best
    let (cg, ca) = (best_g.1, best_a.1);
    for i in -8..=8 {
        let f = 10f64.powf(i as f64 / 8.0);
        let (g, a) = score(cg * f, ca * f);
        if g < best_g.0 {
            best_g = (g, cg * f);
        }
        if a < best_a.0 {
            best_a = (a, ca * f);
        }
        progress();
    }
    Oracle {
        q_gyr: best_g.1,
        q_acc: best_a.1,
        output: run_filter(rec, &kf_with(base, best_g.1, best_a.1)),
    }
}
