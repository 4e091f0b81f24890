//! `mti allan --plot`: a log–log Allan deviation figure, one panel per sensor (gyr, acc), the
//! three axes in three colours, each topic's curve with its confidence bars, and the fitted
//! IEEE Std 952 lines (N: slope −½, B: the flat 0.664·B, K: slope +½). Several topics are
//! overlaid (the first solid, the others dashed with hollow markers). PNG or SVG by the file's
//! extension. The text uses DejaVu Sans, embedded in the binary (`cli/assets/`), so the figure
//! renders the same on a machine without fonts.

use super::TopicAllan;
use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// DejaVu Sans (Bitstream Vera license, see `cli/assets/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The figure's size, pixels.
pub(crate) const SIZE: (u32, u32) = (1800, 800);

const COLOURS: [RGBColor; 3] = [
    RGBColor(0xd6, 0x27, 0x28), // x red
    RGBColor(0x1f, 0x77, 0xb4), // y blue
    RGBColor(0x2c, 0xa0, 0x2c), // z green
];

fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut res = Ok(());
    ONCE.call_once(|| {
        res = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| anyhow!("the embedded font does not load"));
    });
    res
}

/// Writes the figure of `topics` to `path` (`.png` or `.svg`).
pub(crate) fn write(path: &Path, topics: &[TopicAllan], title: &str) -> Result<()> {
    register_font()?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => {
            let root = BitMapBackend::new(path, SIZE).into_drawing_area();
            draw(&root, topics, title)?;
            root.present()
                .with_context(|| format!("writing {}", path.display()))?;
        }
        Some("svg") => {
            let root = SVGBackend::new(path, SIZE).into_drawing_area();
            draw(&root, topics, title)?;
            root.present()
                .with_context(|| format!("writing {}", path.display()))?;
        }
        _ => bail!(
            "{}: the plot's file name must end in .png or .svg",
            path.display()
        ),
    }
    Ok(())
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing the plot: {e:?}")
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    topics: &[TopicAllan],
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let root = root.margin(12, 4, 4, 4);
    let root = root
        .titled(title, ("sans-serif", 30).into_font())
        .map_err(err)?;
    let panels = root.split_evenly((1, 2));
    for (si, (panel, sensor)) in panels.iter().zip(["gyr", "acc"]).enumerate() {
        let unit = if si == 0 { "rad/s" } else { "m/s²" };
        let range = |f: &dyn Fn(&mti_filter::allan::AxisAllan) -> Vec<f64>| {
            let v: Vec<f64> = topics
                .iter()
                .flat_map(|t| t.axes[3 * si..3 * si + 3].iter().flat_map(f))
                .filter(|x| x.is_finite() && *x > 0.0)
                .collect();
            (
                v.iter().cloned().fold(f64::INFINITY, f64::min),
                v.iter().cloned().fold(0.0, f64::max),
            )
        };
        let (t0, t1) = range(&|a| a.taus_s.clone());
        let (lo, _) = range(&|a| a.ci_low.clone());
        let (_, hi) = range(&|a| a.ci_high.clone());
        let (lo2, hi2) = range(&|a| a.adev.clone());
        let (lo, hi) = (lo.min(lo2), hi.max(hi2));
        if !(t0.is_finite() && t1 > t0 && lo.is_finite() && hi > lo) {
            bail!("nothing to plot for {sensor}: no finite Allan deviation");
        }
        let (t0, t1) = (t0 / 1.5, t1 * 1.5);
        // headroom above the curves for the legend
        let (lo, hi) = (lo / 2.0, hi * 8.0);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("{sensor}: overlapping Allan deviation"),
                ("sans-serif", 26),
            )
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(110)
            .build_cartesian_2d((t0..t1).log_scale(), (lo..hi).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("averaging time τ (s)")
            .y_desc(format!("σ(τ) ({unit})"))
            .label_style(("sans-serif", 20))
            .axis_desc_style(("sans-serif", 22))
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(200, 200, 200))
            .draw()
            .map_err(err)?;
        for (ti, t) in topics.iter().enumerate() {
            for (ai, a) in t.axes[3 * si..3 * si + 3].iter().enumerate() {
                let c = COLOURS[ai];
                let axis = ["x", "y", "z"][ai];
                let pts: Vec<(f64, f64)> = a
                    .taus_s
                    .iter()
                    .zip(&a.adev)
                    .map(|(&x, &y)| (x, y))
                    .filter(|(_, y)| y.is_finite() && *y > 0.0)
                    .collect();
                let label = if topics.len() > 1 {
                    format!("{axis} {}", t.topic.name())
                } else {
                    axis.to_owned()
                };
                let stroke = c.stroke_width(3);
                if ti == 0 {
                    chart
                        .draw_series(LineSeries::new(pts.clone(), stroke))
                        .map_err(err)?
                        .label(label)
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 30, y)], c.stroke_width(3))
                        });
                    chart
                        .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
                        .map_err(err)?;
                } else {
                    chart
                        .draw_series(DashedLineSeries::new(pts.clone(), 10, 6, stroke))
                        .map_err(err)?
                        .label(label)
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 12, y)], c.stroke_width(3))
                        });
                    chart
                        .draw_series(pts.iter().map(|&p| Circle::new(p, 5, c.stroke_width(2))))
                        .map_err(err)?;
                }
                // confidence bars
                chart
                    .draw_series(
                        a.taus_s
                            .iter()
                            .zip(a.ci_low.iter().zip(&a.ci_high).zip(&a.adev))
                            .filter(|(_, ((l, h), y))| {
                                l.is_finite() && **l > 0.0 && h.is_finite() && y.is_finite()
                            })
                            .map(|(&x, ((&l, &h), &y))| {
                                ErrorBar::new_vertical(x, l, y, h, c.stroke_width(2), 8)
                            }),
                    )
                    .map_err(err)?;
                // fitted lines of the first topic (the others are filtered streams, not the
                // sensor's noise), thin, in the axis' colour, a decade beyond their fit range
                if ti > 0 {
                    continue;
                }
                let fit = c.mix(0.55).stroke_width(2);
                let in_range = |v: &[(f64, f64)]| -> Vec<(f64, f64)> {
                    v.iter()
                        .copied()
                        .filter(|&(_, y)| y >= lo && y <= hi)
                        .collect()
                };
                let grid: Vec<f64> = (0..=60)
                    .map(|i| t0 * (t1 / t0).powf(i as f64 / 60.0))
                    .collect();
                if let Some(n) = a.n {
                    let line: Vec<(f64, f64)> = grid.iter().map(|&x| (x, n / x.sqrt())).collect();
                    chart
                        .draw_series(DashedLineSeries::new(in_range(&line), 4, 6, fit))
                        .map_err(err)?;
                }
                if let Some(k) = a.k {
                    let start = a.terms.k_fit_taus_s.map_or(t0, |(l, _)| l / 10.0);
                    let line: Vec<(f64, f64)> = grid
                        .iter()
                        .filter(|&&x| x >= start)
                        .map(|&x| (x, k * (x / 3.0).sqrt()))
                        .collect();
                    chart
                        .draw_series(DashedLineSeries::new(in_range(&line), 4, 6, fit))
                        .map_err(err)?;
                }
                if let (Some(b), Some(bt)) = (a.b, a.b_tau_s) {
                    let y = 0.664 * b;
                    chart
                        .draw_series(LineSeries::new(vec![(bt / 4.0, y), (bt * 4.0, y)], fit))
                        .map_err(err)?;
                    chart
                        .draw_series(std::iter::once(TriangleMarker::new((bt, y), 9, c.filled())))
                        .map_err(err)?;
                }
            }
        }
        // a legend entry for the fits
        let grey = RGBColor(90, 90, 90);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(t0, hi * 10.0), (t0, hi * 10.0)],
                grey,
            )))
            .map_err(err)?
            .label(if topics.len() > 1 {
                format!(
                    "fits of {}: N (−½), K (+½) dashed; 0.664·B ▲",
                    topics[0].topic.name()
                )
            } else {
                "fits: N (−½), K (+½) dashed; 0.664·B ▲".to_owned()
            })
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 30, y)], grey.stroke_width(2))
            });
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .legend_area_size(44)
            .label_font(("sans-serif", 20))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}
