//! The certificate's plots, drawn with `plotters`' SVG backend into strings for inline `<svg>`.
//!
//! Only the SVG backend is built (no font rendering): text is emitted as SVG `<text>` for the
//! browser to lay out, and the library's layout uses a crude estimate of text widths, so the
//! label areas are sized generously.

use std::fmt::Display;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use trical_solver::gravity::GravityCheck;
use trical_solver::model::{COEFFICIENT_COUNT, COEFFICIENT_NAMES};
use trical_solver::report::SolutionReport;
use trical_solver::thermal::ThermalModel;
use trical_solver::Reading;

use crate::error::ReportError;
use crate::format::{mounting_starts, MICRO};
use crate::thermal::{anchor_c, celsius};

const WIDTH: u32 = 1000;
const HEIGHT: u32 = 380;
pub(crate) const FONT: &str = "sans-serif";
pub(crate) const LEGEND_HEIGHT: u32 = 30;

pub(crate) const PASS_COLOR: RGBColor = RGBColor(31, 90, 160);
pub(crate) const FAIL_COLOR: RGBColor = RGBColor(200, 30, 30);
const BAND_COLOR: RGBColor = RGBColor(46, 139, 87);
pub(crate) const GRID_COLOR: RGBColor = RGBColor(225, 225, 225);
pub(crate) const LIGHT_GRID_COLOR: RGBColor = RGBColor(242, 242, 242);
pub(crate) const AXIS_COLOR: RGBColor = RGBColor(120, 120, 120);
pub(crate) const CHANNEL_COLORS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 110, 0),
    RGBColor(44, 150, 44),
];
/// The cross terms' six series: the channels' colours, then three more.
const CROSS_COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 110, 0),
    RGBColor(44, 150, 44),
    RGBColor(148, 80, 170),
    RGBColor(140, 86, 75),
    RGBColor(200, 60, 130),
];
const OUT_OF_RANGE_COLOR: RGBColor = RGBColor(150, 150, 150);
/// Points on each model curve.
const CURVE_POINTS: usize = 41;

/// Turns any drawing error into a [`ReportError::Plot`].
pub(crate) trait OrPlot<T> {
    fn or_plot(self, plot: &'static str) -> Result<T, ReportError>;
}

impl<T, E: Display> OrPlot<T> for Result<T, E> {
    fn or_plot(self, plot: &'static str) -> Result<T, ReportError> {
        self.map_err(|e| ReportError::Plot {
            plot,
            message: e.to_string(),
        })
    }
}

/// The half-height of the gravity plot's y axis, µg: the band and every point, with a margin.
pub(crate) fn gravity_y_limit_ug(checks: &[&GravityCheck]) -> f64 {
    let mut limit: f64 = 1e-3;
    for c in checks {
        let band = c.g_admissible_g * MICRO;
        if band.is_finite() {
            limit = limit.max(1.3 * band);
        }
        for a in &c.attitudes {
            let d = a.deviation_g.abs() * MICRO;
            if d.is_finite() {
                limit = limit.max(1.1 * d);
            }
        }
    }
    limit
}

/// The gravity check: `|g_p| - g` (µg) of each attitude as a point, blue inside the
/// admissible band and red outside, against the band `+-g_adm` drawn shaded (the seed's
/// Fig. 6), with dividers between mountings when the readings are known.
pub(crate) fn gravity_plot(
    check: &GravityCheck,
    readings: Option<&[Reading]>,
    y_limit_ug: f64,
    label: &str,
) -> Result<String, ReportError> {
    const NAME: &str = "gravity check";
    let n = check.attitudes.len().max(1);
    let band = check.g_admissible_g * MICRO;
    let x_range = 0.5..(n as f64 + 0.5);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).or_plot(NAME)?;
        let (legend_area, body) = root.split_vertically(LEGEND_HEIGHT);
        let mut items: Vec<(Mark, String)> = Vec::new();
        let mut chart = ChartBuilder::on(&body)
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(76)
            .build_cartesian_2d(x_range.clone(), -y_limit_ug..y_limit_ug)
            .or_plot(NAME)?;
        chart
            .configure_mesh()
            .x_labels(n.min(20))
            .y_labels(9)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .x_desc("attitude (stop number, in test order)")
            .y_desc("|g_p| - g (µg)")
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 17))
            .max_light_lines(1)
            .light_line_style(LIGHT_GRID_COLOR)
            .bold_line_style(GRID_COLOR)
            .axis_style(AXIS_COLOR)
            .draw()
            .or_plot(NAME)?;
        if band.is_finite() {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x_range.start, -band), (x_range.end, band)],
                    BAND_COLOR.mix(0.16).filled(),
                )))
                .or_plot(NAME)?;
            items.push((
                Mark::Band(BAND_COLOR),
                format!("admissible band ±{band:.0} µg"),
            ));
            for edge in [-band, band] {
                chart
                    .draw_series(LineSeries::new(
                        [(x_range.start, edge), (x_range.end, edge)],
                        BAND_COLOR.stroke_width(1),
                    ))
                    .or_plot(NAME)?;
            }
        }
        chart
            .draw_series(LineSeries::new(
                [(x_range.start, 0.0), (x_range.end, 0.0)],
                AXIS_COLOR.stroke_width(1),
            ))
            .or_plot(NAME)?;
        draw_mounting_dividers(&mut chart, readings, y_limit_ug, NAME)?;
        let points = |pass: bool| {
            check
                .attitudes
                .iter()
                .enumerate()
                .filter(move |(_, a)| a.pass == pass && a.deviation_g.is_finite())
                .map(|(i, a)| ((i + 1) as f64, a.deviation_g * MICRO))
                .collect::<Vec<_>>()
        };
        chart
            .draw_series(
                points(true)
                    .into_iter()
                    .map(|p| Circle::new(p, 4, PASS_COLOR.filled())),
            )
            .or_plot(NAME)?;
        items.push((Mark::Dot(PASS_COLOR), format!("{label}: within the band")));
        let failing = points(false);
        if !failing.is_empty() {
            chart
                .draw_series(
                    failing
                        .into_iter()
                        .map(|p| Cross::new(p, 6, FAIL_COLOR.stroke_width(2))),
                )
                .or_plot(NAME)?;
            items.push((
                Mark::Cross(FAIL_COLOR),
                format!("{label}: outside the band"),
            ));
        }
        draw_legend(&legend_area, &items, NAME)?;
        root.present().or_plot(NAME)?;
    }
    Ok(inline(
        buf,
        &format!("Gravity check of {label}: |g_p| - g per attitude against the admissible band"),
    ))
}

/// Residuals (µV) of every stop used, one series per channel, rows flagged as outliers marked
/// by a shaded column, with dividers between mountings when the readings are known.
pub(crate) fn residual_plot(
    report: &SolutionReport,
    readings: Option<&[Reading]>,
) -> Result<String, ReportError> {
    const NAME: &str = "residuals";
    let rows = report
        .residuals
        .iter()
        .map(|r| r.row)
        .chain(readings.map(|r| r.len()))
        .max()
        .unwrap_or(0)
        .max(1);
    let mut limit: f64 = 1e-3;
    for r in &report.residuals {
        for v in r.residual_v {
            if v.is_finite() {
                limit = limit.max(1.15 * v.abs() * MICRO);
            }
        }
    }
    let x_range = 0.5..(rows as f64 + 0.5);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).or_plot(NAME)?;
        let (legend_area, body) = root.split_vertically(LEGEND_HEIGHT);
        let mut items: Vec<(Mark, String)> = Vec::new();
        let mut chart = ChartBuilder::on(&body)
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(76)
            .build_cartesian_2d(x_range.clone(), -limit..limit)
            .or_plot(NAME)?;
        chart
            .configure_mesh()
            .x_labels(rows.min(20))
            .y_labels(9)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format_tick(*y))
            .x_desc("stop (row of readings.csv)")
            .y_desc("residual, measured - model (µV)")
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 17))
            .max_light_lines(1)
            .light_line_style(LIGHT_GRID_COLOR)
            .bold_line_style(GRID_COLOR)
            .axis_style(AXIS_COLOR)
            .draw()
            .or_plot(NAME)?;
        if !report.outliers.is_empty() {
            chart
                .draw_series(report.outliers.iter().map(|&row| {
                    let x = row as f64;
                    Rectangle::new(
                        [(x - 0.5, -limit), (x + 0.5, limit)],
                        FAIL_COLOR.mix(0.15).filled(),
                    )
                }))
                .or_plot(NAME)?;
            items.push((Mark::Band(FAIL_COLOR), "flagged as outlier".to_string()));
        }
        chart
            .draw_series(LineSeries::new(
                [(x_range.start, 0.0), (x_range.end, 0.0)],
                AXIS_COLOR.stroke_width(1),
            ))
            .or_plot(NAME)?;
        draw_mounting_dividers(&mut chart, readings, limit, NAME)?;
        for (c, color) in CHANNEL_COLORS.iter().enumerate() {
            let points: Vec<(f64, f64)> = report
                .residuals
                .iter()
                .filter(|r| r.residual_v[c].is_finite())
                .map(|r| (r.row as f64, r.residual_v[c] * MICRO))
                .collect();
            chart
                .draw_series(LineSeries::new(
                    points.clone(),
                    color.mix(0.45).stroke_width(1),
                ))
                .or_plot(NAME)?;
            let channel = ["x", "y", "z"][c];
            let label = format!("channel {channel} (U{channel})");
            let color = *color;
            match c {
                0 => {
                    chart
                        .draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))
                        .or_plot(NAME)?;
                    items.push((Mark::Dot(color), label));
                }
                1 => {
                    chart
                        .draw_series(
                            points
                                .iter()
                                .map(|&p| TriangleMarker::new(p, 4, color.filled())),
                        )
                        .or_plot(NAME)?;
                    items.push((Mark::Triangle(color), label));
                }
                _ => {
                    chart
                        .draw_series(
                            points
                                .iter()
                                .map(|&p| Cross::new(p, 3, color.stroke_width(2))),
                        )
                        .or_plot(NAME)?;
                    items.push((Mark::Cross(color), label));
                }
            }
        }
        draw_legend(&legend_area, &items, NAME)?;
        root.present().or_plot(NAME)?;
    }
    Ok(inline(buf, "Residuals per stop and channel, microvolts"))
}

/// One coefficient in a temperature plot: the plotted change is `(value - reference) * factor`.
struct ThermalSeries {
    index: usize,
    factor: f64,
}

/// The models' values where the plots' changes are measured from ([`anchor_c`]).
fn reference_values(model: &ThermalModel, name: &'static str) -> Result<[f64; 12], ReportError> {
    model.evaluate(anchor_c(model)).or_plot(name)
}

/// The temperatures of the model curves: the calibrated range only, never beyond it.
fn curve_temperatures(model: &ThermalModel) -> Vec<f64> {
    let [lo, hi] = model.range_c;
    (0..CURVE_POINTS)
        .map(|k| lo + (hi - lo) * k as f64 / (CURVE_POINTS - 1) as f64)
        .collect()
}

/// The model's 12 values along [`curve_temperatures`].
fn curve_values(model: &ThermalModel) -> Vec<(f64, [f64; 12])> {
    curve_temperatures(model)
        .into_iter()
        .filter_map(|t| model.evaluate(t).ok().map(|v| (t, v)))
        .collect()
}

/// The offsets U0x, U0y, U0z against temperature: the change from the value at `T_ref` (mV
/// when it reaches a millivolt, else µV), the solved points with their ±1 sigma bars and the
/// model curves over the calibrated range.
pub(crate) fn thermal_offset_plot(model: &ThermalModel) -> Result<String, ReportError> {
    const NAME: &str = "offsets against temperature";
    let reference = reference_values(model, NAME)?;
    let mut largest: f64 = 0.0;
    for i in 0..3 {
        for p in &model.points {
            let s = p.std.map_or(0.0, |s| s[i]);
            largest = largest.max((p.coefficients[i] - reference[i]).abs() + s);
        }
        for (_, v) in curve_values(model) {
            largest = largest.max((v[i] - reference[i]).abs());
        }
    }
    let (factor, unit) = if largest >= 1e-3 {
        (1e3, "mV")
    } else {
        (MICRO, "µV")
    };
    let series: Vec<ThermalSeries> = (0..3)
        .map(|index| ThermalSeries { index, factor })
        .collect();
    thermal_plot(
        model,
        &series,
        &CHANNEL_COLORS,
        &format!("offset change, U0 - U0(T_ref) ({unit})"),
        NAME,
        &format!(
            "Offsets U0x, U0y, U0z against temperature: change from the value at T_ref, {unit}"
        ),
    )
}

/// The scale factors Kxx, Kyy, Kzz against temperature: the relative change from the value at
/// `T_ref`, ppm.
pub(crate) fn thermal_scale_plot(model: &ThermalModel) -> Result<String, ReportError> {
    const NAME: &str = "scale factors against temperature";
    let reference = reference_values(model, NAME)?;
    let series: Vec<ThermalSeries> = [3, 7, 11]
        .into_iter()
        .map(|index| ThermalSeries {
            index,
            factor: per_million(reference[index]),
        })
        .collect();
    thermal_plot(
        model,
        &series,
        &CHANNEL_COLORS,
        "relative change, K / K(T_ref) - 1 (ppm)",
        NAME,
        "Scale factors Kxx, Kyy, Kzz against temperature: relative change from the value at \
         T_ref, ppm",
    )
}

/// The six cross terms against temperature: the change from the value at `T_ref` in ppm of
/// the channel's scale factor (about µrad of axis misalignment).
pub(crate) fn thermal_cross_plot(model: &ThermalModel) -> Result<String, ReportError> {
    const NAME: &str = "cross terms against temperature";
    let reference = reference_values(model, NAME)?;
    let series: Vec<ThermalSeries> = [4, 5, 6, 8, 9, 10]
        .into_iter()
        .map(|index| {
            let diagonal = 3 + 4 * ((index - 3) / 3);
            ThermalSeries {
                index,
                factor: per_million(reference[diagonal]),
            }
        })
        .collect();
    thermal_plot(
        model,
        &series,
        &CROSS_COLORS,
        "change, (Kij - Kij(T_ref)) / Kii (ppm)",
        NAME,
        "Cross terms against temperature: change from the value at T_ref, ppm of the \
         channel's scale factor",
    )
}

/// `1e6 / reference`, or `1e6` for a zero or non-finite reference (a plot of nonsense rather
/// than none).
fn per_million(reference: f64) -> f64 {
    if reference.is_finite() && reference != 0.0 {
        MICRO / reference
    } else {
        MICRO
    }
}

/// A coefficient-against-temperature plot: the calibrated range with the regions outside it
/// shaded, each series' points (±1 sigma bars when the solutions have uncertainties) and its
/// model curve over the calibrated range only.
fn thermal_plot(
    model: &ThermalModel,
    series: &[ThermalSeries],
    colors: &[RGBColor],
    y_desc: &str,
    name: &'static str,
    title: &str,
) -> Result<String, ReportError> {
    let reference = reference_values(model, name)?;
    let curve = curve_values(model);
    let [lo, hi] = model.range_c;
    let span = (hi - lo).abs().max(1.0);
    let pad = (0.06 * span).max(1.0);
    let x_range = (lo - pad)..(hi + pad);
    // Per series: points (T, change, sigma) and the curve (T, change).
    type Points = Vec<(f64, f64, Option<f64>)>;
    let mut data: Vec<(Points, Vec<(f64, f64)>)> = Vec::new();
    let (mut y_min, mut y_max) = (0.0f64, 0.0f64);
    for s in series {
        let i = s.index.min(COEFFICIENT_COUNT - 1);
        let points: Points = model
            .points
            .iter()
            .map(|p| {
                (
                    p.temperature_c,
                    (p.coefficients[i] - reference[i]) * s.factor,
                    p.std.map(|u| u[i] * s.factor.abs()),
                )
            })
            .filter(|(t, y, u)| t.is_finite() && y.is_finite() && u.is_none_or(f64::is_finite))
            .collect();
        let line: Vec<(f64, f64)> = curve
            .iter()
            .map(|(t, v)| (*t, (v[i] - reference[i]) * s.factor))
            .filter(|(_, y)| y.is_finite())
            .collect();
        for &(_, y, u) in &points {
            let u = u.unwrap_or(0.0);
            y_min = y_min.min(y - u);
            y_max = y_max.max(y + u);
        }
        for &(_, y) in &line {
            y_min = y_min.min(y);
            y_max = y_max.max(y);
        }
        data.push((points, line));
    }
    let y_span = y_max - y_min;
    let (y_min, y_max) = if y_span > 1e-12 {
        (y_min - 0.12 * y_span, y_max + 0.12 * y_span)
    } else {
        (y_min - 1.0, y_max + 1.0)
    };
    let cap = 0.006 * (x_range.end - x_range.start);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).or_plot(name)?;
        let (legend_area, body) = root.split_vertically(LEGEND_HEIGHT);
        let mut items: Vec<(Mark, String)> = Vec::new();
        let mut chart = ChartBuilder::on(&body)
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(76)
            .build_cartesian_2d(x_range.clone(), y_min..y_max)
            .or_plot(name)?;
        chart
            .configure_mesh()
            .x_labels(12)
            .y_labels(9)
            .x_label_formatter(&|x| format_tick(*x))
            .y_label_formatter(&|y| format_tick(*y))
            .x_desc("block temperature (°C)")
            .y_desc(y_desc)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 17))
            .max_light_lines(1)
            .light_line_style(LIGHT_GRID_COLOR)
            .bold_line_style(GRID_COLOR)
            .axis_style(AXIS_COLOR)
            .draw()
            .or_plot(name)?;
        chart
            .draw_series(
                [(x_range.start, lo), (hi, x_range.end)]
                    .into_iter()
                    .map(|(a, b)| {
                        Rectangle::new(
                            [(a, y_min), (b, y_max)],
                            OUT_OF_RANGE_COLOR.mix(0.18).filled(),
                        )
                    }),
            )
            .or_plot(name)?;
        chart
            .draw_series(LineSeries::new(
                [(x_range.start, 0.0), (x_range.end, 0.0)],
                AXIS_COLOR.stroke_width(1),
            ))
            .or_plot(name)?;
        for (k, (s, (points, line))) in series.iter().zip(&data).enumerate() {
            let color = colors[k % colors.len()];
            chart
                .draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))
                .or_plot(name)?;
            for &(t, y, u) in points {
                let Some(u) = u.filter(|u| *u > 0.0) else {
                    continue;
                };
                let style = color.stroke_width(1);
                chart
                    .draw_series([
                        PathElement::new(vec![(t, y - u), (t, y + u)], style),
                        PathElement::new(vec![(t - cap, y - u), (t + cap, y - u)], style),
                        PathElement::new(vec![(t - cap, y + u), (t + cap, y + u)], style),
                    ])
                    .or_plot(name)?;
            }
            let xy = points.iter().map(|&(t, y, _)| (t, y));
            let label = COEFFICIENT_NAMES
                .get(s.index)
                .copied()
                .unwrap_or("?")
                .to_string();
            match k % 3 {
                0 => {
                    chart
                        .draw_series(xy.map(|p| Circle::new(p, 4, color.filled())))
                        .or_plot(name)?;
                    items.push((Mark::Dot(color), label));
                }
                1 => {
                    chart
                        .draw_series(xy.map(|p| TriangleMarker::new(p, 5, color.filled())))
                        .or_plot(name)?;
                    items.push((Mark::Triangle(color), label));
                }
                _ => {
                    chart
                        .draw_series(xy.map(|p| Cross::new(p, 5, color.stroke_width(2))))
                        .or_plot(name)?;
                    items.push((Mark::Cross(color), label));
                }
            }
        }
        items.push((Mark::Line(AXIS_COLOR), "fitted model".to_string()));
        items.push((
            Mark::Band(OUT_OF_RANGE_COLOR),
            "outside the calibrated range".to_string(),
        ));
        draw_legend(&legend_area, &items, name)?;
        root.present().or_plot(name)?;
    }
    Ok(inline(
        buf,
        &format!(
            "{title}; calibrated range {} to {} °C",
            celsius(lo),
            celsius(hi)
        ),
    ))
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_mounting_dividers(
    chart: &mut Chart<'_, '_>,
    readings: Option<&[Reading]>,
    y_limit: f64,
    name: &'static str,
) -> Result<(), ReportError> {
    for (start, mounting) in mounting_starts(readings) {
        let x = start as f64 - 0.5;
        if start > 1 {
            chart
                .draw_series(LineSeries::new(
                    [(x, -y_limit), (x, y_limit)],
                    AXIS_COLOR.mix(0.8).stroke_width(1),
                ))
                .or_plot(name)?;
        }
        chart
            .draw_series(std::iter::once(Text::new(
                mounting,
                (x + 0.4, y_limit * 0.97),
                (FONT, 16).into_font().color(&AXIS_COLOR),
            )))
            .or_plot(name)?;
    }
    Ok(())
}

/// A legend entry's symbol.
pub(crate) enum Mark {
    Band(RGBColor),
    Dot(RGBColor),
    Triangle(RGBColor),
    Cross(RGBColor),
    Line(RGBColor),
}

/// The legend as one row above the chart, so it never hides a point. Text widths are not
/// known to the SVG backend, so entries are spaced by a generous estimate.
pub(crate) fn draw_legend(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    items: &[(Mark, String)],
    name: &'static str,
) -> Result<(), ReportError> {
    let y = LEGEND_HEIGHT as i32 / 2 + 2;
    let mut x = 90;
    let style = (FONT, 16).into_font().color(&BLACK);
    for (mark, text) in items {
        match mark {
            Mark::Band(c) => area.draw(&Rectangle::new(
                [(x - 9, y - 6), (x + 9, y + 6)],
                c.mix(0.3).filled(),
            )),
            Mark::Dot(c) => area.draw(&Circle::new((x, y), 4, c.filled())),
            Mark::Triangle(c) => area.draw(&TriangleMarker::new((x, y), 5, c.filled())),
            Mark::Cross(c) => area.draw(&Cross::new((x, y), 5, c.stroke_width(2))),
            Mark::Line(c) => area.draw(&PathElement::new(
                vec![(x - 10, y), (x + 10, y)],
                c.stroke_width(2),
            )),
        }
        .or_plot(name)?;
        area.draw(&Text::new(
            text.clone(),
            (x + 16, y),
            style.clone().pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .or_plot(name)?;
        x += 48 + 8 * text.chars().count() as i32;
    }
    Ok(())
}

/// A y tick: few decimals for small ranges, none for large.
pub(crate) fn format_tick(y: f64) -> String {
    if y == 0.0 {
        "0".to_string()
    } else if y.abs() >= 10.0 {
        format!("{y:.0}")
    } else if y.abs() >= 1.0 {
        format!("{y:.1}")
    } else if y.abs() >= 0.1 {
        format!("{y:.2}")
    } else {
        format!("{y:.1e}")
    }
}

/// Makes the backend's document fit for inline HTML: no namespace URL (HTML5 puts `<svg>` in
/// the SVG namespace itself, and the page then holds no URL at all), an accessible name, and a
/// class for the stylesheet.
fn inline(svg: String, title: &str) -> String {
    let svg = svg.replacen(" xmlns=\"http://www.w3.org/2000/svg\"", "", 1);
    svg.replacen(
        "<svg ",
        &format!(
            "<svg class=\"plot\" role=\"img\" aria-label=\"{}\" ",
            crate::markup::escape_html(title)
        ),
        1,
    )
}

#[cfg(test)]
mod tests {
    use trical_solver::thermal::{TemperaturePoint, ThermalOptions};

    use super::*;

    /// A model of two temperatures, U0x changing by `u0x_per_c` V/°C.
    fn model(u0x_per_c: f64) -> ThermalModel {
        let points: Vec<TemperaturePoint> = [0.0, 40.0]
            .into_iter()
            .map(|t| {
                let mut coefficients = [0.0; 12];
                coefficients[0] = 0.1 + u0x_per_c * (t - 20.0);
                for d in [3, 7, 11] {
                    coefficients[d] = 1.0;
                }
                TemperaturePoint {
                    temperature_c: t,
                    temperature_std_c: None,
                    coefficients,
                    std: Some([1e-7; 12]),
                    common_std: None,
                    common_effects: Vec::new(),
                    second_order: None,
                }
            })
            .collect();
        ThermalModel::fit(&points, &ThermalOptions::default()).unwrap()
    }

    #[test]
    fn model_curves_stay_within_the_calibrated_range() {
        let m = model(1e-5);
        let t = curve_temperatures(&m);
        assert_eq!(t.first(), Some(&0.0));
        assert_eq!(t.last(), Some(&40.0));
        assert!(t.iter().all(|t| (0.0..=40.0).contains(t)));
        assert_eq!(curve_values(&m).len(), CURVE_POINTS);
    }

    #[test]
    fn offsets_are_shown_in_millivolts_once_they_reach_one() {
        assert!(thermal_offset_plot(&model(1e-4)).unwrap().contains("(mV)"));
        assert!(thermal_offset_plot(&model(1e-6)).unwrap().contains("(µV)"));
    }

    #[test]
    fn a_reference_outside_the_range_is_taken_at_the_nearest_end() {
        let mut m = model(1e-5);
        m.reference_c = 60.0;
        assert_eq!(anchor_c(&m), 40.0);
        assert!(thermal_scale_plot(&m).is_ok());
    }
}
