//! `peghole plot`: force/torque traces of a run log over time, task phases shaded — the
//! paper's Fig. 7 (F/T during the task); `--raw` overlays the raw reading on the compensated
//! one, the paper's Fig. 6 (before and after gravity/bias compensation).
//!
//! The format follows the output's extension: `.svg` or `.png`. Text is drawn with the
//! embedded DejaVu Sans (`assets/fonts`), so neither format needs system fonts.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, anyhow, bail};
use peghole_log::CycleRecord;
use peghole_log::read::LogFile;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::cli::font::{FONT_FAMILY, register_font};

/// Flags of `peghole plot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log (from `insert --log` or `calibrate --log`).
    pub file: PathBuf,
    /// Output image: `.svg` or `.png`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Overlay the raw sensor reading (bias and tool weight included) on the compensated
    /// wrench (the paper's Fig. 6).
    #[arg(long)]
    pub raw: bool,
    /// Image width in pixels.
    #[arg(long, default_value_t = 1200)]
    pub width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 800)]
    pub height: u32,
}

/// At most this many points per trace: min/max decimation keeps peaks visible while an hour
/// at 1 kHz (3.6 M cycles) stays a plot a browser can open.
const MAX_POINTS: usize = 4000;

/// Runs `peghole plot`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let format = match args.output.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("svg") => Format::Svg,
        Some(e) if e.eq_ignore_ascii_case("png") => Format::Png,
        _ => bail!("output {} must end in .svg or .png", args.output.display()),
    };
    let log =
        LogFile::open(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let cycles = log.cycles()?;
    if cycles.is_empty() {
        bail!("{} has no cycle records to plot", args.file.display());
    }
    let phase_names = log.phase_names()?;
    let title = args
        .file
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let plot = Plot {
        cycles: &cycles,
        phase_names: &phase_names,
        raw: args.raw,
        title: &title,
    };
    register_font()?;
    let size = (args.width.max(200), args.height.max(200));
    match format {
        Format::Svg => {
            let root = SVGBackend::new(&args.output, size).into_drawing_area();
            plot.draw(&root)
                .map_err(|e| drawing_error(&args.output, e))?;
            root.present().map_err(|e| drawing_error(&args.output, e))?;
        }
        Format::Png => {
            let root = BitMapBackend::new(&args.output, size).into_drawing_area();
            plot.draw(&root)
                .map_err(|e| drawing_error(&args.output, e))?;
            root.present().map_err(|e| drawing_error(&args.output, e))?;
        }
    }
    println!(
        "wrote {} ({} cycles, {:.3} s)",
        args.output.display(),
        cycles.len(),
        cycles.last().map_or(0.0, |c| c.time_s) - cycles[0].time_s
    );
    Ok(ExitCode::SUCCESS)
}

enum Format {
    Svg,
    Png,
}

fn drawing_error(path: &Path, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing {}: {e}", path.display())
}

struct Plot<'a> {
    cycles: &'a [CycleRecord],
    phase_names: &'a [String],
    raw: bool,
    title: &'a str,
}

/// Light phase backgrounds, one per phase index (cycled).
const PHASE_COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];
/// x, y, z traces.
const AXIS_COLORS: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
];

/// Consecutive cycles of one phase: (phase, first time, last time).
fn phase_spans(cycles: &[CycleRecord]) -> Vec<(u8, f64, f64)> {
    let mut spans: Vec<(u8, f64, f64)> = Vec::new();
    for c in cycles {
        match spans.last_mut() {
            Some((phase, _, end)) if *phase == c.phase => *end = c.time_s,
            Some((_, _, end)) => {
                // The span ends where the next begins, so shading has no holes.
                *end = c.time_s;
                spans.push((c.phase, c.time_s, c.time_s));
            }
            None => spans.push((c.phase, c.time_s, c.time_s)),
        }
    }
    spans
}

/// Min/max decimation to at most `MAX_POINTS` points; non-finite values are dropped.
fn decimate(points: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    let all: Vec<(f64, f64)> = points
        .filter(|(t, v)| t.is_finite() && v.is_finite())
        .collect();
    if all.len() <= MAX_POINTS {
        return all;
    }
    let per_bucket = all.len().div_ceil(MAX_POINTS / 2);
    let mut out = Vec::with_capacity(MAX_POINTS);
    for bucket in all.chunks(per_bucket) {
        let (mut lo, mut hi) = (bucket[0], bucket[0]);
        for &p in bucket {
            if p.1 < lo.1 {
                lo = p;
            }
            if p.1 > hi.1 {
                hi = p;
            }
        }
        if lo.0 <= hi.0 {
            out.extend([lo, hi]);
        } else {
            out.extend([hi, lo]);
        }
    }
    out
}

fn value_range<'a>(traces: impl Iterator<Item = &'a Vec<(f64, f64)>>) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in traces.flatten() {
        lo = lo.min(p.1);
        hi = hi.max(p.1);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return -1.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad)..(hi + pad)
}

impl Plot<'_> {
    fn phase_name(&self, phase: u8) -> String {
        self.phase_names
            .get(usize::from(phase))
            .cloned()
            .unwrap_or_else(|| format!("phase {phase}"))
    }

    fn trace(&self, pick: impl Fn(&CycleRecord) -> f64) -> Vec<(f64, f64)> {
        decimate(self.cycles.iter().map(|c| (c.time_s, pick(c))))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let root = root.titled(
            &format!(
                "{}: {}",
                self.title,
                if self.raw {
                    "raw (light) and compensated wrench, sensor frame"
                } else {
                    "compensated external wrench, sensor frame"
                }
            ),
            (FONT_FAMILY, 20),
        )?;
        let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 / 2);
        self.panel(&top, 0, "force [N]", ["Fx", "Fy", "Fz"])?;
        self.panel(&bottom, 3, "torque [N·m]", ["Mx", "My", "Mz"])?;
        Ok(())
    }

    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        first: usize,
        y_label: &str,
        names: [&str; 3],
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let compensated: Vec<Vec<(f64, f64)>> = (0..3)
            .map(|i| self.trace(|c| c.wrench_ext_in_sensor[first + i]))
            .collect();
        let raw: Vec<Vec<(f64, f64)>> = if self.raw {
            (0..3)
                .map(|i| self.trace(|c| c.wrench_raw_in_sensor[first + i]))
                .collect()
        } else {
            Vec::new()
        };
        let t0 = self.cycles.first().map_or(0.0, |c| c.time_s);
        let t1 = self.cycles.last().map_or(1.0, |c| c.time_s);
        let t_range = if t1 > t0 { t0..t1 } else { t0..t0 + 1e-3 };
        let y = value_range(compensated.iter().chain(raw.iter()));

        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(t_range, y.clone())?;
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc(y_label)
            .label_style((FONT_FAMILY, 13))
            .axis_desc_style((FONT_FAMILY, 14))
            .light_line_style(WHITE.mix(0.0))
            .draw()?;

        let mut labelled = [false; 256];
        for (phase, a, b) in phase_spans(self.cycles) {
            let color = PHASE_COLORS[usize::from(phase) % PHASE_COLORS.len()];
            let rect = Rectangle::new([(a, y.start), (b, y.end)], color.mix(0.12).filled());
            let series = chart.draw_series(std::iter::once(rect))?;
            if !labelled[usize::from(phase)] {
                labelled[usize::from(phase)] = true;
                series.label(self.phase_name(phase)).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 15, y + 5)], color.mix(0.3).filled())
                });
            }
        }
        for (i, points) in raw.into_iter().enumerate() {
            let color = AXIS_COLORS[i];
            chart
                .draw_series(LineSeries::new(points, color.mix(0.35).stroke_width(1)))?
                .label(format!("{} raw", names[i]))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 15, y)], color.mix(0.35)));
        }
        for (i, points) in compensated.into_iter().enumerate() {
            let color = AXIS_COLORS[i];
            chart
                .draw_series(LineSeries::new(points, color.stroke_width(1)))?
                .label(names[i])
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 15, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .label_font((FONT_FAMILY, 12))
            .draw()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_spans_tile_the_time_axis() {
        let cycles: Vec<CycleRecord> = [0u8, 0, 1, 1, 1, 3]
            .iter()
            .enumerate()
            .map(|(i, &phase)| CycleRecord {
                cycle: i as u64,
                time_s: i as f64,
                phase,
                ..CycleRecord::default()
            })
            .collect();
        assert_eq!(
            phase_spans(&cycles),
            vec![(0, 0.0, 2.0), (1, 2.0, 5.0), (3, 5.0, 5.0)]
        );
    }

    #[test]
    fn decimation_keeps_extremes_and_bounds_the_size() {
        let n = 100_000;
        let points = (0..n).map(|i| {
            let t = i as f64;
            let v = if i == 54_321 {
                1e3
            } else if i == 7 {
                -1e3
            } else {
                (t * 0.01).sin()
            };
            (t, v)
        });
        let out = decimate(points.chain([(f64::NAN, 0.0)]));
        assert!(out.len() <= MAX_POINTS, "{} points", out.len());
        assert!(out.contains(&(54_321.0, 1e3)) && out.contains(&(7.0, -1e3)));
        assert!(out.windows(2).all(|w| w[0].0 <= w[1].0), "time order kept");
    }
}
