//! `usm plot`: SVG and PNG figures of a recorded run (plotters).

use std::path::{Path, PathBuf};

use plotters::drawing::DrawingAreaErrorKind;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::record::read_messages;

/// Draws one figure into `STEM.svg` and `STEM.png` of `$size` pixels
/// (see [`Legend::canvas`]): `$draw` is evaluated with `$root` bound to each
/// backend's drawing area and returns a `Result`; a failure becomes a
/// `CliError::Runtime` naming the file. Evaluates to the two paths.
macro_rules! svg_and_png {
    ($stem:expr, $size:expr, |$root:ident| $draw:expr) => {{
        let stem: &std::path::Path = $stem;
        let size: (u32, u32) = $size;
        let mut written: Vec<std::path::PathBuf> = Vec::with_capacity(2);
        for ext in ["svg", "png"] {
            let path = std::path::PathBuf::from(format!("{}.{ext}", stem.display()));
            let r = if ext == "svg" {
                let $root = SVGBackend::new(&path, size).into_drawing_area();
                $draw
            } else {
                let $root = BitMapBackend::new(&path, size).into_drawing_area();
                $draw
            };
            r.map_err(|e| {
                super::CliError::Runtime(format!("cannot draw {}: {e}", path.display()))
            })?;
            written.push(path);
        }
        written
    }};
}
pub(crate) use svg_and_png;

/// One figure: a title, axis labels and named series `(x, y)`.
#[derive(Clone)]
struct Figure {
    file: &'static str,
    title: &'static str,
    x_label: &'static str,
    y_label: &'static str,
    series: Vec<(String, Vec<(f64, f64)>)>,
}

fn series(path: &Path, topic: &str, field: &str, scale: f64) -> Result<Vec<(f64, f64)>, String> {
    Ok(read_messages(path, topic)
        .map_err(|e| e.to_string())?
        .into_iter()
        .filter_map(|(t, v)| v[field].as_f64().map(|y| (t as f64 * 1e-6, y * scale)))
        .collect())
}

const TIME: &str = "time [ms]";

/// Figures of `usm analyze`'s report: spectra, the operating envelope per
/// period and every stator harmonic's amplitude per period.
fn analysis_figures(file: &Path) -> Result<Vec<Figure>, String> {
    let r = crate::analysis::analyze(file, &crate::analysis::AnalysisOptions::default())?;
    let f_max = 3.0 * r.excitation_frequency_hz;
    let spectra = r
        .spectra
        .iter()
        .map(|(name, f, l)| {
            (
                name.clone(),
                f.iter()
                    .zip(l)
                    .filter(|(f, _)| **f <= f_max)
                    .map(|(f, l)| (f * 1e-3, l.max(-160.0)))
                    .collect(),
            )
        })
        .collect();
    let ms: Vec<f64> = r.period_end_s.iter().map(|t| t * 1e3).collect();
    let envelope = vec![(
        "operating envelope".to_string(),
        ms.iter()
            .zip(&r.envelope_m)
            .map(|(t, a)| (*t, a * 1e6))
            .collect(),
    )];
    let harmonics = r
        .harmonics
        .iter()
        .filter(|h| h.body == "stator")
        .map(|h| {
            (
                format!("harmonic {}", h.harmonic),
                ms.iter()
                    .zip(&h.per_period_m)
                    .filter(|(_, a)| **a > 0.0)
                    .map(|(t, a)| (*t, a.log10()))
                    .collect(),
            )
        })
        .collect();
    Ok(vec![
        Figure {
            file: "spectra.svg",
            title: "Spectra (Hann window, dB re each signal's peak at the excitation)",
            x_label: "frequency [kHz]",
            y_label: "level [dB]",
            series: spectra,
        },
        Figure {
            file: "envelope.svg",
            title: "Operating-mode envelope per excitation period",
            x_label: TIME,
            y_label: "operating amplitude [µm]",
            series: envelope,
        },
        Figure {
            file: "harmonics.svg",
            title: "Stator harmonic amplitudes per excitation period",
            x_label: TIME,
            y_label: "log10 of the amplitude [m]",
            series: harmonics,
        },
    ])
}

/// Writes the standard figures of `file` into `dir`; returns the files written.
pub fn plot_run(file: &Path, dir: &Path) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let figures = [
        Figure {
            file: "speed.svg",
            title: "Rotor speed",
            x_label: TIME,
            y_label: "speed [rpm]",
            series: vec![(
                "rotor speed".into(),
                series(file, "/rotor/state", "speed_rpm", 1.0)?,
            )],
        },
        Figure {
            file: "torque.svg",
            title: "Contact torque (full ring)",
            x_label: TIME,
            y_label: "torque [N m]",
            series: vec![
                (
                    "contact torque".into(),
                    series(file, "/rotor/state", "torque_nm", 1.0)?,
                ),
                (
                    "load torque".into(),
                    series(file, "/rotor/state", "load_torque_nm", 1.0)?,
                ),
            ],
        },
        Figure {
            file: "stator.svg",
            title: "Stator operating pair",
            x_label: TIME,
            y_label: "displacement [µm]",
            series: vec![
                (
                    "cos mode".into(),
                    series(file, "/stator/modes", "operating_cos_m", 1e6)?,
                ),
                (
                    "sin mode".into(),
                    series(file, "/stator/modes", "operating_sin_m", 1e6)?,
                ),
                (
                    "operating amplitude".into(),
                    series(file, "/stator/modes", "operating_amplitude_m", 1e6)?,
                ),
            ],
        },
        Figure {
            file: "currents.svg",
            title: "Electrode currents",
            x_label: TIME,
            y_label: "current [A]",
            series: vec![
                (
                    "electrode A".into(),
                    series(file, "/electrical", "current_a_a", 1.0)?,
                ),
                (
                    "electrode B".into(),
                    series(file, "/electrical", "current_b_a", 1.0)?,
                ),
            ],
        },
        Figure {
            file: "contact.svg",
            title: "Contact and stick fractions of the modelled length",
            x_label: TIME,
            y_label: "fraction",
            series: vec![
                (
                    "in contact".into(),
                    series(file, "/contact", "contact_fraction", 1.0)?,
                ),
                (
                    "sticking".into(),
                    series(file, "/contact", "stick_fraction", 1.0)?,
                ),
            ],
        },
    ];
    let mut figures = figures.to_vec();
    // A run too short for the analysis (under one period, a few samples)
    // still gets its time series.
    match analysis_figures(file) {
        Ok(extra) => figures.extend(extra),
        Err(e) => eprintln!("usm plot: no spectra, envelope or harmonic figures: {e}"),
    }
    let mut written = Vec::new();
    for fig in &figures {
        let legend = fig.legend();
        let size = legend.canvas((900, 420));
        let out = dir.join(fig.file);
        draw(
            SVGBackend::new(&out, size).into_drawing_area(),
            fig,
            &legend,
        )
        .map_err(|e| format!("cannot draw {}: {e}", out.display()))?;
        written.push(out.clone());
        let png = out.with_extension("png");
        draw(
            BitMapBackend::new(&png, size).into_drawing_area(),
            fig,
            &legend,
        )
        .map_err(|e| format!("cannot draw {}: {e}", png.display()))?;
        written.push(png);
    }
    Ok(written)
}

/// The frame every figure of the CLI shares: white background, title,
/// labelled axes over the points' padded ranges, the mesh drawn.
pub(crate) type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The font family every figure's text names: the SVG's `font-family`, and
/// for PNG the bundled DejaVu Sans (src/cli/fonts, no system font needed).
pub(crate) const FONT: &str = "sans-serif";

/// Registers the bundled font under [`FONT`], once per process.
pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes = include_bytes!("fonts/DejaVuSans.ttf");
        let parsed = plotters::style::register_font(FONT, FontStyle::Normal, bytes).is_ok();
        assert!(parsed, "the bundled font parses");
    });
}

/// How a legend entry shows its series.
#[derive(Clone, Copy)]
pub(crate) enum Mark {
    /// A short line, with a circle (radius, style) on its middle if given.
    Line(LineStyle, Option<(u32, ShapeStyle)>),
    /// A cross (reference points).
    Cross(ShapeStyle),
    /// A circle (radius, style).
    Circle(u32, ShapeStyle),
}

/// A figure's legend, drawn in a box right of the plot so that it never
/// covers data (plotters' own series labels are clipped to the plot).
pub(crate) struct Legend {
    entries: Vec<(String, Mark)>,
    width: u32,
}

/// Legend text size, line pitch, sample width and box padding (px).
const LEGEND_FONT: u32 = 14;
const LEGEND_ROW: i32 = 20;
const LEGEND_SAMPLE: i32 = 34;
const LEGEND_PAD: i32 = 10;
/// Between the plot's right edge and the legend box (px).
const LEGEND_GAP: i32 = 14;

fn legend_font() -> TextStyle<'static> {
    TextStyle::from((FONT, LEGEND_FONT).into_font())
}

impl Legend {
    /// Entries with an empty label are left out; none, no legend.
    pub(crate) fn new(entries: Vec<(String, Mark)>) -> Self {
        register_font();
        let entries: Vec<(String, Mark)> =
            entries.into_iter().filter(|(l, _)| !l.is_empty()).collect();
        let font = (FONT, LEGEND_FONT).into_font();
        let text = entries
            .iter()
            .map(|(l, _)| font.box_size(l).map_or(9 * l.len() as u32, |(w, _)| w))
            .max();
        let width = text.map_or(0, |t| {
            t + (LEGEND_GAP + 4 * LEGEND_PAD + LEGEND_SAMPLE) as u32
        });
        Self { entries, width }
    }

    /// The canvas of a figure whose plot is `base` (width, height): widened by
    /// the legend, heightened if its rows need it.
    pub(crate) fn canvas(&self, (w, h): (u32, u32)) -> (u32, u32) {
        let rows = (self.entries.len() as i32 * LEGEND_ROW + 2 * LEGEND_PAD + 80) as u32;
        (w + self.width, h.max(rows))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
        plot: (i32, i32),
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (right, top) = plot;
        let x0 = right + LEGEND_GAP;
        let x1 = x0 + self.width as i32 - LEGEND_GAP - LEGEND_PAD;
        let y1 = top + 2 * LEGEND_PAD + LEGEND_ROW * self.entries.len() as i32;
        root.draw(&Rectangle::new([(x0, top), (x1, y1)], WHITE.filled()))?;
        root.draw(&Rectangle::new(
            [(x0, top), (x1, y1)],
            RGBColor(160, 160, 160),
        ))?;
        let font = legend_font().pos(Pos::new(HPos::Left, VPos::Center));
        for (k, (label, mark)) in self.entries.iter().enumerate() {
            let y = top + LEGEND_PAD + LEGEND_ROW * k as i32 + LEGEND_ROW / 2;
            let sx = x0 + LEGEND_PAD;
            let mid = (sx + LEGEND_SAMPLE / 2, y);
            match *mark {
                Mark::Line(style, dot) => {
                    style.draw_sample(root, (sx, y))?;
                    if let Some((r, m)) = dot {
                        root.draw(&Circle::new(mid, r, m))?;
                    }
                }
                Mark::Cross(m) => root.draw(&Cross::new(mid, 5, m))?,
                Mark::Circle(r, m) => root.draw(&Circle::new(mid, r, m))?,
            }
            root.draw(&Text::new(
                label.as_str(),
                (sx + LEGEND_SAMPLE + LEGEND_PAD, y),
                font.clone(),
            ))?;
        }
        Ok(())
    }
}

/// Distinct line colours on white (Tableau 10).
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Dash and gap (px) cycled past six lines, where colours alone blur.
const DASHES: [Option<(u32, u32)>; 4] = [None, Some((12, 5)), Some((5, 4)), Some((2, 3))];

/// How a line is drawn: colour, dash and gap (px; None solid), width.
#[derive(Clone, Copy)]
pub(crate) struct LineStyle {
    pub color: RGBColor,
    pub dash: Option<(u32, u32)>,
    pub width: u32,
}

impl LineStyle {
    /// Line `i` of `n`: its own colour, and when `n > 6` a dash pattern too.
    pub(crate) fn nth(i: usize, n: usize, width: u32) -> Self {
        Self {
            color: PALETTE[i % PALETTE.len()],
            dash: if n > 6 {
                DASHES[i % DASHES.len()]
            } else {
                None
            },
            width,
        }
    }

    fn shape(self) -> ShapeStyle {
        self.color.stroke_width(self.width)
    }

    /// Draws the points as a line in this style.
    pub(crate) fn draw<'a, DB: DrawingBackend + 'a>(
        self,
        chart: &mut Chart<'a, DB>,
        points: &[(f64, f64)],
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let pts = points.iter().copied();
        match self.dash {
            None => chart.draw_series(LineSeries::new(pts, self.shape()))?,
            Some((d, g)) => chart.draw_series(DashedLineSeries::new(pts, d, g, self.shape()))?,
        };
        Ok(())
    }

    /// The legend's short line from `(x, y)`.
    fn draw_sample<DB: DrawingBackend>(
        self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
        (x, y): (i32, i32),
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let ends = vec![(x, y), (x + LEGEND_SAMPLE, y)];
        match self.dash {
            None => root.draw(&PathElement::new(ends, self.shape())),
            Some((d, g)) => root.draw(&DashedPathElement::new(ends, d, g, self.shape())),
        }
    }
}

pub(crate) fn chart_frame<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, plotters::coord::Shift>,
    (title, x_label, y_label): (&str, &str, &str),
    points: impl Iterator<Item = (f64, f64)>,
    x_pad: f64,
    legend: &Legend,
) -> Result<Chart<'a, DB>, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    register_font();
    let (xs, ys) = padded_ranges(points, x_pad);
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 20))
        .margin(12)
        .margin_right(12 + legend.width)
        .x_label_area_size(44)
        .y_label_area_size(78)
        .build_cartesian_2d(xs, ys)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()?;
    Ok(chart)
}

/// The legend right of the plot and the final present of a figure.
pub(crate) fn finish_chart<'a, DB: DrawingBackend + 'a>(
    chart: &Chart<'a, DB>,
    root: &DrawingArea<DB, plotters::coord::Shift>,
    legend: &Legend,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    if !legend.entries.is_empty() {
        let (xs, ys) = chart.plotting_area().get_pixel_range();
        legend.draw(root, (xs.end, ys.start))?;
    }
    root.present()?;
    Ok(())
}

/// Axis ranges of the points: x padded by `x_pad` of its span, y by 5 %
/// (a flat series by 5 % of its level); unit ranges without points.
pub(crate) fn padded_ranges(
    points: impl Iterator<Item = (f64, f64)>,
    x_pad: f64,
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !(x0.is_finite() && y0.is_finite()) {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let px = x_pad * (x1 - x0);
    let py = if y1 > y0 {
        0.05 * (y1 - y0)
    } else {
        1e-12_f64.max(y0.abs() * 0.05)
    };
    ((x0 - px)..(x1 + px), (y0 - py)..(y1 + py))
}

impl Figure {
    fn styles(&self) -> impl Iterator<Item = LineStyle> + '_ {
        let n = self.series.len();
        (0..n).map(move |i| LineStyle::nth(i, n, 1))
    }

    /// A single series needs no legend: the title names it.
    fn legend(&self) -> Legend {
        if self.series.len() < 2 {
            return Legend::new(Vec::new());
        }
        let names = self.series.iter().map(|(name, _)| name.clone());
        Legend::new(
            names
                .zip(self.styles())
                .map(|(l, s)| (l, Mark::Line(s, None)))
                .collect(),
        )
    }
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    fig: &Figure,
    legend: &Legend,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let mut chart = chart_frame(
        &root,
        (fig.title, fig.x_label, fig.y_label),
        fig.series.iter().flat_map(|(_, s)| s.iter().copied()),
        0.0,
        legend,
    )?;
    for ((_, s), style) in fig.series.iter().zip(fig.styles()) {
        style.draw(&mut chart, s)?;
    }
    finish_chart(&chart, &root, legend)
}
