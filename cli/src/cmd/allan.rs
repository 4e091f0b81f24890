//! `mti allan FILE.mcap [--topic raw|filtered ...] [--json] [--plot F.png|svg]
//! [--emit-config F.toml] [--kalibr F.yaml] [--detrend]`: the Allan deviation of a static recording, its
//! IEEE Std 952 noise terms per axis, a figure, and the parameters they give a filter or Kalibr.

use crate::allan::{self, JsonAxis, Topic, TopicAllan};
use crate::common::Common;
use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mti_filter::allan::{AllanOptions, TauSpec, emit_config, kalibr_yaml};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `mti allan`.
#[derive(Debug, Args)]
pub(crate) struct AllanArgs {
    /// The recording (MCAP, as written by `mti record`).
    file: PathBuf,
    /// Channel(s) to analyse; give it several times to overlay them in the plot.
    #[arg(long, value_enum, default_values_t = vec![Topic::Raw])]
    topic: Vec<Topic>,
    /// One JSON object per axis (SI units) instead of the table.
    #[arg(long)]
    json: bool,
    /// Write a log–log figure (.png or .svg).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Write the `[filter.gyr]`/`[filter.acc]` noise figures (TOML) of the first topic.
    #[arg(long, value_name = "F.toml")]
    emit_config: Option<PathBuf>,
    /// Write a Kalibr IMU noise file (YAML) of the first topic.
    #[arg(long, value_name = "F.yaml")]
    kalibr: Option<PathBuf>,
    /// Averaging times per decade.
    #[arg(long, default_value_t = 10)]
    points_per_decade: u32,
    /// Remove each axis' straight-line fit (the rate ramp R: a warm-up or temperature drift)
    /// before the analysis. It also removes the straight-line part of a rate random walk, which
    /// lowers K (3 % in the median of ten 3-hour records, much more in a few).
    #[arg(long)]
    detrend: bool,
}

/// Samples per axis above which a progress bar is shown.
const LONG_INPUT: usize = 200_000;

/// Runs `mti allan`.
pub(crate) fn run(common: &Common, args: AllanArgs) -> Result<()> {
    let mut topics = args.topic.clone();
    topics.dedup();
    let path = &args.file;
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(format!("reading {}", path.display()));
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    let t_read = Instant::now();
    let data = allan::read_topics(path, Some(common.device.as_str()), &topics)
        .or_else(|_| allan::read_topics(path, None, &topics))
        .with_context(|| format!("mti allan {}", path.display()))?;
    tracing::debug!(
        "read {} in {:.3} s",
        path.display(),
        t_read.elapsed().as_secs_f64()
    );
    let long = data.iter().any(|(_, d)| d.len() > LONG_INPUT);
    bar.disable_steady_tick();
    if long {
        bar.set_length(data.len() as u64);
    } else {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    let options = AllanOptions {
        taus: TauSpec::PerDecade(args.points_per_decade),
        detrend: args.detrend,
        ..AllanOptions::default()
    };
    let mut results: Vec<TopicAllan> = Vec::new();
    for (t, d) in &data {
        bar.set_message(format!("{} Allan deviation", t.name()));
        let t0 = Instant::now();
        results.push(allan::analyse(
            *t,
            d,
            &options,
            &path.display().to_string(),
        )?);
        tracing::debug!(
            "{}: 6 axes of {} samples analysed in {:.3} s",
            t.name(),
            d.len(),
            t0.elapsed().as_secs_f64()
        );
        bar.inc(1);
    }
    bar.finish_and_clear();
    if args.json {
        let several = results.len() > 1;
        for t in &results {
            for ((sensor, axis), a) in allan::AXES.iter().zip(&t.axes) {
                let line = JsonAxis {
                    topic: several.then_some(t.topic.name()),
                    sensor,
                    axis,
                    allan: a,
                    k_sd_ln_bound: allan::k_precision(a, t.samples as f64 / t.rate_hz),
                };
                println!("{}", serde_json::to_string(&line)?);
            }
        }
    } else {
        for t in &results {
            println!("{}", allan::table(t));
        }
    }
    let name = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    if let Some(p) = &args.plot {
        allan::plot::write(p, &results, &format!("Allan deviation of {name}"))
            .with_context(|| format!("plotting {} to {}", path.display(), p.display()))?;
        tracing::info!("wrote {}", p.display());
    }
    let first = results.first().context("no topic analysed")?;
    let (gyr, acc) = first.figures();
    if let Some(p) = &args.emit_config {
        let duration_s = first.samples as f64 / first.rate_hz;
        for (name, axes) in [("gyr", &first.axes[..3]), ("acc", &first.axes[3..])] {
            if let Some((worst, hours)) = allan::k_precision_warning(axes, duration_s) {
                tracing::warn!(
                    "{}: the {name} rate_random_walk written to {} is pinned only to ±{:.0} % by {:.2} h of data (Cramér–Rao); {} would pin it to ±{:.0} %",
                    path.display(),
                    p.display(),
                    100.0 * worst,
                    duration_s / 3600.0,
                    allan::hours_text(hours),
                    100.0 * allan::K_PRECISION_GOAL
                );
            }
        }
        let text = emit_config(&gyr, &acc, &format!("{name} ({})", first.topic.name()));
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
        tracing::info!("wrote {}", p.display());
    }
    if let Some(p) = &args.kalibr {
        let topic = format!("/mti/{}/imu", common.device);
        let text = kalibr_yaml(&gyr, &acc, first.rate_hz, &topic)
            .with_context(|| format!("{}: Kalibr noise file", path.display()))?;
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
        tracing::info!("wrote {}", p.display());
    }
    Ok(())
}
