//! `peghole plot`: force/torque traces of a run log over time, task phases shaded — the
//! paper's Fig. 7 (F/T during the task); `--raw` overlays the raw reading on the compensated
//! one, the paper's Fig. 6 (before and after gravity/bias compensation).
//!
//! The format follows the output's extension: `.svg` or `.png`. Text is drawn with the
//! embedded DejaVu Sans (`assets/fonts`), so neither format needs system fonts.
//!
//! Memory does not grow with the log: two streaming passes over the cycle records, the first
//! counting them (and noting the phase spans, at most [`MAX_SPANS`]), the second keeping each
//! trace's min/max per bucket of cycles, at most [`MAX_POINTS`] points a trace. A truncated log
//! (a killed run) is plotted up to its last complete chunk, with a note on stderr.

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
    /// Image width in pixels, 200–4096.
    #[arg(long, default_value_t = 1200, value_parser = clap::value_parser!(u32).range(200..=MAX_SIDE_PX))]
    pub width: u32,
    /// Image height in pixels, 200–4096.
    #[arg(long, default_value_t = 800, value_parser = clap::value_parser!(u32).range(200..=MAX_SIDE_PX))]
    pub height: u32,
}

/// Largest image side, pixels: a 4096 × 4096 PNG is a 48 MiB frame buffer, within the 200 MB a
/// `plot` of any log may use (issue #15).
const MAX_SIDE_PX: i64 = 4096;

/// At most this many points per trace: min/max decimation keeps peaks visible while an hour
/// at 1 kHz (3.6 M cycles) stays a plot a browser can open.
const MAX_POINTS: usize = 4000;

/// At most this many shaded phase spans; later phase changes extend the last span (a run has
/// a handful; a crafted log could switch every cycle).
const MAX_SPANS: usize = 1000;

/// Runs `peghole plot`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let format = match args.output.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("svg") => Format::Svg,
        Some(e) if e.eq_ignore_ascii_case("png") => Format::Png,
        _ => bail!("output {} must end in .svg or .png", args.output.display()),
    };
    let log =
        LogFile::open(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    if let Some(t) = log.truncation() {
        tracing::warn!(
            "{} is truncated (its writer did not finish): plotting its complete records, the \
             last {} bytes are cut",
            args.file.display(),
            t.cut_bytes()
        );
    }
    let reading = || format!("reading {}", args.file.display());
    let mut overview = Overview::default();
    log.for_each_cycle(|c| overview.push(&c))
        .with_context(reading)?;
    let Some((t0, t1)) = overview.time_range else {
        bail!("{} has no cycle records to plot", args.file.display());
    };
    let per_bucket = bucket_size(overview.count);
    let mut compensated: [Series; 6] = std::array::from_fn(|_| Series::new(per_bucket));
    let mut raw: [Series; 6] = std::array::from_fn(|_| Series::new(per_bucket));
    log.for_each_cycle(|c| {
        for i in 0..6 {
            compensated[i].push(c.time_s, c.wrench_ext_in_sensor[i]);
            if args.raw {
                raw[i].push(c.time_s, c.wrench_raw_in_sensor[i]);
            }
        }
    })
    .with_context(reading)?;
    let phase_names = log.phase_names()?;
    let title = args
        .file
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let plot = Plot {
        compensated: compensated.map(Series::finish),
        raw: args.raw.then(|| raw.map(Series::finish)),
        spans: &overview.spans,
        time_range: (t0, t1),
        phase_names: &phase_names,
        title: &title,
    };
    register_font()?;
    let size = (args.width, args.height);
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
        overview.count,
        t1 - t0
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
    /// Decimated compensated wrench traces, one per axis.
    compensated: [Vec<(f64, f64)>; 6],
    /// Decimated raw wrench traces, with `--raw`.
    raw: Option<[Vec<(f64, f64)>; 6]>,
    spans: &'a [(u8, f64, f64)],
    /// First and last cycle time, s.
    time_range: (f64, f64),
    phase_names: &'a [String],
    title: &'a str,
}

/// Light phase backgrounds, one per phase index (cycled for a log that names more phases
/// than these; the task's own phases each have their own).
const PHASE_COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
const _: () = assert!(PHASE_COLORS.len() >= peghole_task::Phase::ALL.len());
/// x, y, z traces.
const AXIS_COLORS: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
];

/// The first pass: how many cycles, their time range, and the phase spans
/// (phase, first time, last time) of consecutive cycles, at most [`MAX_SPANS`].
#[derive(Default)]
struct Overview {
    count: u64,
    time_range: Option<(f64, f64)>,
    spans: Vec<(u8, f64, f64)>,
}

impl Overview {
    fn push(&mut self, c: &CycleRecord) {
        self.count += 1;
        self.time_range = Some(match self.time_range {
            None => (c.time_s, c.time_s),
            Some((first, _)) => (first, c.time_s),
        });
        let full = self.spans.len() >= MAX_SPANS;
        match self.spans.last_mut() {
            Some((phase, _, end)) if *phase == c.phase || full => *end = c.time_s,
            Some((_, _, end)) => {
                // The span ends where the next begins, so shading has no holes.
                *end = c.time_s;
                self.spans.push((c.phase, c.time_s, c.time_s));
            }
            None => self.spans.push((c.phase, c.time_s, c.time_s)),
        }
    }
}

/// Cycles per decimation bucket for `count` cycles: 1 (every point) up to [`MAX_POINTS`],
/// else enough that the min and max of each bucket make at most [`MAX_POINTS`] points.
fn bucket_size(count: u64) -> u64 {
    if count <= MAX_POINTS as u64 {
        1
    } else {
        count.div_ceil(MAX_POINTS as u64 / 2)
    }
}

/// One trace, min/max-decimated as it streams: each bucket of `per_bucket` cycles leaves its
/// lowest and highest finite point, in time order; non-finite values are dropped.
struct Series {
    per_bucket: u64,
    in_bucket: u64,
    /// Lowest and highest point of the open bucket.
    extremes: Option<((f64, f64), (f64, f64))>,
    out: Vec<(f64, f64)>,
}

impl Series {
    fn new(per_bucket: u64) -> Self {
        Self {
            per_bucket: per_bucket.max(1),
            in_bucket: 0,
            extremes: None,
            out: Vec::new(),
        }
    }

    fn push(&mut self, t: f64, v: f64) {
        if t.is_finite() && v.is_finite() {
            let p = (t, v);
            self.extremes = Some(match self.extremes {
                None => (p, p),
                Some((lo, hi)) => (if v < lo.1 { p } else { lo }, if v > hi.1 { p } else { hi }),
            });
        }
        self.in_bucket += 1;
        if self.in_bucket == self.per_bucket {
            self.close_bucket();
        }
    }

    fn close_bucket(&mut self) {
        self.in_bucket = 0;
        match self.extremes.take() {
            None => {}
            Some((lo, hi)) if lo == hi => self.out.push(lo),
            Some((lo, hi)) if lo.0 <= hi.0 => self.out.extend([lo, hi]),
            Some((lo, hi)) => self.out.extend([hi, lo]),
        }
    }

    fn finish(mut self) -> Vec<(f64, f64)> {
        self.close_bucket();
        self.out
    }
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

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let root = root.titled(
            &format!(
                "{}: {}",
                self.title,
                if self.raw.is_some() {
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
        let compensated = &self.compensated[first..first + 3];
        let raw: &[Vec<(f64, f64)>] = match &self.raw {
            Some(raw) => &raw[first..first + 3],
            None => &[],
        };
        let (t0, t1) = self.time_range;
        let t_range = if t1 > t0 && t0.is_finite() && t1.is_finite() {
            t0..t1
        } else {
            let t0 = if t0.is_finite() { t0 } else { 0.0 };
            t0..t0 + 1e-3
        };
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
        for &(phase, a, b) in self.spans {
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
        for (i, points) in raw.iter().enumerate() {
            let color = AXIS_COLORS[i];
            chart
                .draw_series(LineSeries::new(
                    points.iter().copied(),
                    color.mix(0.35).stroke_width(1),
                ))?
                .label(format!("{} raw", names[i]))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 15, y)], color.mix(0.35)));
        }
        for (i, points) in compensated.iter().enumerate() {
            let color = AXIS_COLORS[i];
            chart
                .draw_series(LineSeries::new(
                    points.iter().copied(),
                    color.stroke_width(1),
                ))?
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
        let mut o = Overview::default();
        for (i, &phase) in [0u8, 0, 1, 1, 1, 3].iter().enumerate() {
            o.push(&CycleRecord {
                cycle: i as u64,
                time_s: i as f64,
                phase,
                ..CycleRecord::default()
            });
        }
        assert_eq!(o.spans, vec![(0, 0.0, 2.0), (1, 2.0, 5.0), (3, 5.0, 5.0)]);
        assert_eq!((o.count, o.time_range), (6, Some((0.0, 5.0))));
    }

    #[test]
    fn phase_spans_stop_growing_at_the_cap() {
        let mut o = Overview::default();
        for i in 0..10 * MAX_SPANS as u64 {
            o.push(&CycleRecord {
                cycle: i,
                time_s: i as f64,
                phase: (i % 2) as u8,
                ..CycleRecord::default()
            });
        }
        assert_eq!(o.spans.len(), MAX_SPANS);
        assert_eq!(o.spans.last().unwrap().2, (10 * MAX_SPANS - 1) as f64);
    }

    #[test]
    fn decimation_keeps_extremes_and_bounds_the_size() {
        let n = 100_000u64;
        let mut series = Series::new(bucket_size(n + 1));
        for i in 0..n {
            let t = i as f64;
            let v = if i == 54_321 {
                1e3
            } else if i == 7 {
                -1e3
            } else {
                (t * 0.01).sin()
            };
            series.push(t, v);
        }
        series.push(f64::NAN, 0.0);
        let out = series.finish();
        assert!(out.len() <= MAX_POINTS, "{} points", out.len());
        assert!(out.len() > MAX_POINTS / 2, "{} points", out.len());
        assert!(out.contains(&(54_321.0, 1e3)) && out.contains(&(7.0, -1e3)));
        assert!(out.windows(2).all(|w| w[0].0 <= w[1].0), "time order kept");
        assert!(out.iter().all(|p| p.0.is_finite() && p.1.is_finite()));
    }

    #[test]
    fn short_traces_keep_every_finite_point() {
        let mut series = Series::new(bucket_size(3));
        for (t, v) in [(0.0, 1.0), (1.0, f64::INFINITY), (2.0, -1.0)] {
            series.push(t, v);
        }
        assert_eq!(series.finish(), vec![(0.0, 1.0), (2.0, -1.0)]);
    }
}
