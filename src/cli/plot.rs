//! `usm plot`: SVG and PNG figures of a recorded run (plotters).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::record::read_messages;

/// Draws one figure into `STEM.svg` and `STEM.png` (900 x 480): `$draw` is
/// evaluated with `$root` bound to each backend's drawing area and returns
/// a `Result`; a failure becomes a `CliError::Runtime` naming the file.
/// Evaluates to the two paths.
macro_rules! svg_and_png {
    ($stem:expr, |$root:ident| $draw:expr) => {{
        let stem: &std::path::Path = $stem;
        let mut written: Vec<std::path::PathBuf> = Vec::with_capacity(2);
        for ext in ["svg", "png"] {
            let path = std::path::PathBuf::from(format!("{}.{ext}", stem.display()));
            let r = if ext == "svg" {
                let $root = SVGBackend::new(&path, (900, 480)).into_drawing_area();
                $draw
            } else {
                let $root = BitMapBackend::new(&path, (900, 480)).into_drawing_area();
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
                format!("stator {}", h.harmonic),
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
            y_label: "dB",
            series: spectra,
        },
        Figure {
            file: "envelope.svg",
            title: "Operating-mode envelope per excitation period",
            x_label: TIME,
            y_label: "um",
            series: envelope,
        },
        Figure {
            file: "harmonics.svg",
            title: "Stator harmonic amplitudes per excitation period",
            x_label: TIME,
            y_label: "log10 amplitude [m]",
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
            y_label: "rpm",
            series: vec![(
                "speed".into(),
                series(file, "/rotor/state", "speed_rpm", 1.0)?,
            )],
        },
        Figure {
            file: "torque.svg",
            title: "Contact torque (full ring)",
            x_label: TIME,
            y_label: "N m",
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
            y_label: "um",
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
                    "amplitude".into(),
                    series(file, "/stator/modes", "operating_amplitude_m", 1e6)?,
                ),
            ],
        },
        Figure {
            file: "currents.svg",
            title: "Electrode currents",
            x_label: TIME,
            y_label: "A",
            series: vec![
                (
                    "I_A".into(),
                    series(file, "/electrical", "current_a_a", 1.0)?,
                ),
                (
                    "I_B".into(),
                    series(file, "/electrical", "current_b_a", 1.0)?,
                ),
            ],
        },
        Figure {
            file: "contact.svg",
            title: "Contact fraction",
            x_label: TIME,
            y_label: "1",
            series: vec![
                (
                    "contact".into(),
                    series(file, "/contact", "contact_fraction", 1.0)?,
                ),
                (
                    "stick".into(),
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
        let out = dir.join(fig.file);
        draw(SVGBackend::new(&out, (900, 420)).into_drawing_area(), fig)
            .map_err(|e| format!("cannot draw {}: {e}", out.display()))?;
        written.push(out.clone());
        let png = out.with_extension("png");
        draw(
            BitMapBackend::new(&png, (900, 420)).into_drawing_area(),
            fig,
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
/// for PNG the bundled DejaVu Sans (assets/fonts, no system font needed).
pub(crate) const FONT: &str = "sans-serif";

/// Registers the bundled font under [`FONT`], once per process.
pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        let parsed = plotters::style::register_font(FONT, FontStyle::Normal, bytes).is_ok();
        assert!(parsed, "the bundled font parses");
    });
}

pub(crate) fn chart_frame<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: impl Iterator<Item = (f64, f64)>,
    x_pad: f64,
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
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(xs, ys)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()?;
    Ok(chart)
}

/// The legend box and the final present of a figure.
pub(crate) fn finish_chart<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    root: &DrawingArea<DB, plotters::coord::Shift>,
    legend: bool,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    if legend {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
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

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    fig: &Figure,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let mut chart = chart_frame(
        &root,
        fig.title,
        fig.x_label,
        fig.y_label,
        fig.series.iter().flat_map(|(_, s)| s.iter().copied()),
        0.0,
    )?;
    let colours = [BLUE, RED, GREEN, MAGENTA, BLACK];
    for (i, (name, s)) in fig.series.iter().enumerate() {
        let c = colours[i % colours.len()];
        chart
            .draw_series(LineSeries::new(s.iter().copied(), c.stroke_width(1)))?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
    }
    finish_chart(&mut chart, &root, true)
}
