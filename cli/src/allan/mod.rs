//! `mti allan`: the Allan analysis of a recording's static data, per topic and axis, and the
//! text table of its noise terms. The plot is in [`plot`].

pub(crate) mod plot;

use anyhow::{Context, Result, bail};
use mti_filter::allan::{self, AllanOptions, AxisAllan, TriadFigures, units};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// Which channel of a recording is analysed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Topic {
    /// The driver's `raw` samples.
    Raw,
    /// The filter service's `filtered` samples.
    Filtered,
}

impl Topic {
    /// The lower-case name.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Topic::Raw => "raw",
            Topic::Filtered => "filtered",
        }
    }
}

/// Sensor and axis names in the order of the six axes (gyr x, y, z, acc x, y, z).
pub(crate) const AXES: [(&str, &str); 6] = [
    ("gyr", "x"),
    ("gyr", "y"),
    ("gyr", "z"),
    ("acc", "x"),
    ("acc", "y"),
    ("acc", "z"),
];

/// Six axes of samples (gyr x, y, z in rad/s, acc x, y, z in m/s²) and their rate.
#[derive(Debug, Clone)]
pub(crate) struct SixAxes {
    /// Samples per axis.
    pub axes: [Vec<f64>; 6],
    /// Sample rate, Hz.
    pub rate_hz: f64,
}

impl SixAxes {
    /// From per-sample rows (gyr x, y, z, acc x, y, z) and the rate, Hz.
    pub(crate) fn from_rows(rows: impl Iterator<Item = [f64; 6]>, rate_hz: f64) -> Self {
        let mut axes: [Vec<f64>; 6] = Default::default();
        for r in rows {
            for (a, v) in axes.iter_mut().zip(r) {
                a.push(v);
            }
        }
        Self { axes, rate_hz }
    }

    /// Number of samples.
    pub(crate) fn len(&self) -> usize {
        self.axes[0].len()
    }
}

/// The sample rate from measurement stamps (ns): 1/median interval, Hz.
pub(crate) fn rate_from_stamps(stamps: &[u64]) -> Option<f64> {
    let mut d: Vec<u64> = stamps
        .windows(2)
        .filter_map(|w| w[1].checked_sub(w[0]))
        .filter(|&d| d > 0)
        .collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable(mid);
    Some(1e9 / *m as f64)
}

/// Reads `topics` of the recording at `path` (device `device`, or the first found) as six axes
/// each. Errors name the file.
pub(crate) fn read_topics(
    path: &Path,
    device: Option<&str>,
    topics: &[Topic],
) -> Result<Vec<(Topic, SixAxes)>> {
    let need_filtered = topics.contains(&Topic::Filtered);
    let rec = if need_filtered {
        mti_recording::read(path, device).with_context(|| format!("reading {}", path.display()))?
    } else {
        mti_recording::Recording {
            raw: mti_recording::read_raw(path, device)
                .with_context(|| format!("reading {}", path.display()))?,
            ..Default::default()
        }
    };
    let mut out = Vec::new();
    for &t in topics {
        let (stamps, rows): (Vec<u64>, Vec<[f64; 6]>) = match t {
            Topic::Raw => rec
                .raw
                .iter()
                .map(|s| {
                    let (g, a) = (s.gyr, s.acc);
                    (s.stamp_ns, [g[0], g[1], g[2], a[0], a[1], a[2]])
                })
                .unzip(),
            Topic::Filtered => rec
                .filtered
                .iter()
                .map(|s| {
                    let (g, a) = (s.gyr, s.acc);
                    (s.stamp_ns, [g[0], g[1], g[2], a[0], a[1], a[2]])
                })
                .unzip(),
        };
        if rows.len() < allan::MIN_SAMPLES {
            bail!(
                "{}: the {} channel has {} samples, too few for an Allan deviation (at least {})",
                path.display(),
                t.name(),
                rows.len(),
                allan::MIN_SAMPLES
            );
        }
        let rate = rate_from_stamps(&stamps).with_context(|| {
            format!(
                "{}: the {} channel's stamps do not advance: no sample rate",
                path.display(),
                t.name()
            )
        })?;
        out.push((t, SixAxes::from_rows(rows.into_iter(), rate)));
    }
    Ok(out)
}

/// The analysis of one topic: six axes.
#[derive(Debug, Clone)]
pub(crate) struct TopicAllan {
    /// The topic.
    pub topic: Topic,
    /// Samples per axis.
    pub samples: usize,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// gyr x, y, z, acc x, y, z.
    pub axes: Vec<AxisAllan>,
}

impl TopicAllan {
    /// The gyroscope's and the accelerometer's triad figures (means over the axes).
    pub(crate) fn figures(&self) -> (TriadFigures, TriadFigures) {
        (
            allan::triad_params_from(&self.axes[..3]),
            allan::triad_params_from(&self.axes[3..]),
        )
    }
}

/// Analyses the six axes of `data` (all cores). `what` names the data in errors.
pub(crate) fn analyse(
    topic: Topic,
    data: &SixAxes,
    options: &AllanOptions,
    what: &str,
) -> Result<TopicAllan> {
    let refs: Vec<&[f64]> = data.axes.iter().map(Vec::as_slice).collect();
    let res = allan::analyse_axes(&refs, data.rate_hz, options, 0);
    let mut axes = Vec::with_capacity(6);
    for ((sensor, axis), r) in AXES.iter().zip(res) {
        let a =
            r.with_context(|| format!("{what}: {} {sensor} {axis}: Allan analysis", topic.name()))?;
        tracing::debug!(
            "{} {sensor} {axis}: N fit over {:?} s, K fit over {:?} s, model {:?}",
            topic.name(),
            a.terms.n_fit_taus_s,
            a.terms.k_fit_taus_s,
            a.terms.model
        );
        axes.push(a);
    }
    Ok(TopicAllan {
        topic,
        samples: data.len(),
        rate_hz: data.rate_hz,
        axes,
    })
}

/// One line of `mti allan --json`: an axis, SI units.
#[derive(Debug, Serialize)]
pub(crate) struct JsonAxis<'a> {
    /// The topic, present when several were analysed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub topic: Option<&'static str>,
    /// `gyr` or `acc`.
    pub sensor: &'static str,
    /// `x`, `y` or `z`.
    pub axis: &'static str,
    /// Curve and terms (`taus_s`, `adev`, `ci_low`, `ci_high`, `N`, `B`, `B_tau_s`, `K`, `R`,
    /// `R_removed`).
    #[serde(flatten)]
    pub allan: &'a AxisAllan,
    /// The best relative standard error any estimator can give K on a record of this length
    /// at the recovered N and K (Cramér–Rao, sd of ln K; see [`k_precision`]), dimensionless.
    #[serde(rename = "K_sd_ln_bound")]
    pub k_sd_ln_bound: Option<f64>,
}

/// How precisely a record of `duration_s` seconds can pin the K of an axis at all: the
/// Cramér–Rao bound on sd(ln K) at its recovered N and K
/// ([`mti_filter::allan::bounds::k_sd_ln_bound`]), dimensionless. `None` without N or K.
pub(crate) fn k_precision(a: &AxisAllan, duration_s: f64) -> Option<f64> {
    allan::bounds::k_sd_ln_bound(a.n?, a.k?, duration_s)
}

/// Above this Cramér–Rao bound on sd(ln K) the table and `--emit-config` say the record is too
/// short to pin K, and how long a one would pin it to [`K_PRECISION_GOAL`].
pub(crate) const K_PRECISION_WARN: f64 = 0.15;

/// The sd(ln K) a record long enough to pin K is taken to reach, dimensionless.
pub(crate) const K_PRECISION_GOAL: f64 = 0.10;

/// When `axes`' worst K bound for a record of `duration_s` s is above [`K_PRECISION_WARN`]:
/// that bound, and the record length in hours that would bring that axis to
/// [`K_PRECISION_GOAL`] (searched with the bound, `None` beyond 1000 h). `None` when every axis
/// with N and K is pinned well enough.
pub(crate) fn k_precision_warning(
    axes: &[AxisAllan],
    duration_s: f64,
) -> Option<(f64, Option<f64>)> {
    let (worst, a) = axes
        .iter()
        .filter_map(|a| Some((k_precision(a, duration_s)?, a)))
        .max_by(|x, y| x.0.total_cmp(&y.0))?;
    if worst <= K_PRECISION_WARN {
        return None;
    }
    let hours = allan::bounds::k_record_length_for(a.n?, a.k?, K_PRECISION_GOAL, 1000.0 * 3600.0)
        .map(|s| s / 3600.0);
    Some((worst, hours))
}

/// "about H h" for a record length in hours, or "over 1000 h".
pub(crate) fn hours_text(hours: Option<f64>) -> String {
    hours.map_or("over 1000 h".to_owned(), |h| {
        if h < 10.0 {
            format!("about {h:.1} h")
        } else {
            format!("about {h:.0} h")
        }
    })
}

/// How many times larger an axis' rate ramp R is than the slope its rate random walk K alone
/// leaves on a record of `duration_s` seconds by chance
/// ([`mti_filter::allan::trend::chance_slope_sd`]), dimensionless. `None` without R or K.
pub(crate) fn ramp_significance(a: &AxisAllan, duration_s: f64) -> Option<f64> {
    let sd = allan::trend::chance_slope_sd(a.k?, duration_s);
    (sd > 0.0).then(|| a.r.map(|r| r.abs() / sd)).flatten()
}

/// Above this [`ramp_significance`] the table says the ramp is a drift, not chance, and that
/// `--detrend` removes it.
pub(crate) const RAMP_WARN: f64 = 4.0;

fn opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map_or("-".to_owned(), f)
}

/// The text table of one topic's terms, SI and data-sheet units.
pub(crate) fn table(t: &TopicAllan) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} samples at {:.1} Hz ({:.2} h); IEEE Std 952 terms (N at τ = 1 s, B = min σ/0.664, K at τ = 3 s, R the rate's slope){}",
        t.topic.name(),
        t.samples,
        t.rate_hz,
        t.samples as f64 / t.rate_hz / 3600.0,
        if t.axes.iter().any(|a| a.r_removed) {
            "; R's straight line removed first (--detrend)"
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "{:<4} {:<2} {:>28} {:>24} {:>9} {:>28} {:>8} {:>26}",
        "", "", "N", "B", "B τ (s)", "K", "K ±1σ", "R (× chance)"
    );
    let duration_s = t.samples as f64 / t.rate_hz;
    for ((sensor, axis), a) in AXES.iter().zip(&t.axes) {
        let gyr = *sensor == "gyr";
        let n = opt(a.n, |v| {
            if gyr {
                format!(
                    "{v:.3e} rad/s/√Hz {:>6.3} °/√h",
                    units::arw_to_deg_per_rt_h(v)
                )
            } else {
                format!(
                    "{v:.3e} m/s²/√Hz {:>5.1} µg/√Hz",
                    units::vrw_to_ug_per_rt_hz(v)
                )
            }
        });
        let b = opt(a.b, |v| {
            if gyr {
                format!("{v:.3e} rad/s {:>6.2} °/h", units::rad_s_to_deg_per_h(v))
            } else {
                format!("{v:.3e} m/s² {:>6.1} µg", units::m_s2_to_ug(v))
            }
        });
        let bt = opt(a.b_tau_s, |v| format!("{v:.1}"));
        let k = opt(a.k, |v| {
            if gyr {
                format!(
                    "{v:.3e} rad/s/√s {:>6.2} °/h/√h",
                    units::rrw_to_deg_per_h_rt_h(v)
                )
            } else {
                format!(
                    "{v:.3e} m/s²/√s {:>5.2} µg/√s",
                    units::acc_rrw_to_ug_per_rt_s(v)
                )
            }
        });
        let kp = opt(k_precision(a, duration_s), |v| {
            format!("{:.1} %", 100.0 * v)
        });
        let unit = if gyr { "rad/s²" } else { "m/s³" };
        let r = opt(a.r, |v| {
            let times = opt(ramp_significance(a, duration_s), |x| format!("{x:.1}×"));
            format!("{v:+.2e} {unit} {times:>6}")
        });
        let _ = writeln!(
            s,
            "{sensor:<4} {axis:<2} {n:>28} {b:>24} {bt:>9} {k:>28} {kp:>8} {r:>26}"
        );
    }
    let _ = writeln!(
        s,
        "K ±1σ: the Cramér–Rao bound on K's relative error at these N and K for this record's length"
    );
    let _ = writeln!(
        s,
        "R (× chance): the rate's least-squares slope, and how many times the slope rate random walk K leaves by chance (K·√(1.2/T))"
    );
    for ((sensor, axis), a) in AXES.iter().zip(&t.axes) {
        if let Some(x) = ramp_significance(a, duration_s)
            && x > RAMP_WARN
            && !a.r_removed
        {
            let _ = writeln!(
                s,
                "{sensor} {axis}: a rate ramp {x:.0}× what rate random walk leaves by chance: a drift (a warm-up?) that the curve shows as rate random walk; --detrend removes it"
            );
        }
    }
    for (name, axes) in [("gyr", &t.axes[..3]), ("acc", &t.axes[3..])] {
        if let Some((worst, hours)) = k_precision_warning(axes, duration_s) {
            let _ = writeln!(
                s,
                "{name}: this record pins K only to ±{:.0} %; {} would pin it to ±{:.0} %",
                100.0 * worst,
                hours_text(hours),
                100.0 * K_PRECISION_GOAL
            );
        }
    }
    s
}
