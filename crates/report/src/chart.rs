//! A check standard's control charts (`trical_solver::comparison::control_chart`) as one
//! standalone SVG document, drawn with `plotters` like the certificate's plots
//! ([`crate::plot`]): `trical history --chart`.

use plotters::prelude::*;

use crate::error::ReportError;
use crate::format::MICRO;
use crate::plot::{
    draw_legend, format_tick, Mark, OrPlot, AXIS_COLOR, CHANNEL_COLORS, FAIL_COLOR, FONT,
    GRID_COLOR, LEGEND_HEIGHT, LIGHT_GRID_COLOR, PASS_COLOR,
};

/// One check standard's chart to draw (see [`control_charts_svg`]).
pub struct ChartInput<'a> {
    /// Above the chart: the bench and the coefficient.
    pub title: String,
    /// The coefficient's unit (`V`, `V/g`).
    pub unit: String,
    /// The chart.
    pub chart: &'a trical_solver::comparison::ControlChart,
}

/// A check standard's control charts as one standalone SVG document, two charts a row: each
/// calibration's value less the reference (micro-units), its action limits (`|En| = 1`), the
/// EWMA and its limits; a point out of control ringed in red.
pub fn control_charts_svg(charts: &[ChartInput<'_>]) -> Result<String, ReportError> {
    const NAME: &str = "control chart";
    const CELL: (u32, u32) = (620, 300);
    let rows = charts.len().div_ceil(2).max(1) as u32;
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (2 * CELL.0, rows * CELL.1 + LEGEND_HEIGHT))
            .into_drawing_area();
        root.fill(&WHITE).or_plot(NAME)?;
        let (legend_area, body) = root.split_vertically(LEGEND_HEIGHT);
        let cells = body.split_evenly((rows as usize, 2));
        for (input, area) in charts.iter().zip(&cells) {
            let points = &input.chart.points;
            let reference = input.chart.reference;
            let n = points.len().max(1);
            let micro = |v: f64| (v - reference) * MICRO;
            let mut limit: f64 = 1e-9;
            for p in points {
                for v in [
                    micro(p.value),
                    p.limit * MICRO,
                    micro(p.ewma),
                    p.ewma_limit * MICRO,
                ] {
                    if v.is_finite() {
                        limit = limit.max(1.1 * v.abs());
                    }
                }
            }
            let mut chart = ChartBuilder::on(area)
                .caption(&input.title, (FONT, 17))
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(70)
                .build_cartesian_2d(0.5..(n as f64 + 0.5), -limit..limit)
                .or_plot(NAME)?;
            chart
                .configure_mesh()
                .x_labels(n.min(12))
                .y_labels(7)
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| format_tick(*y))
                .x_desc("calibration")
                .y_desc(format!("value - reference (µ{})", input.unit))
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14))
                .light_line_style(LIGHT_GRID_COLOR)
                .bold_line_style(GRID_COLOR)
                .axis_style(AXIS_COLOR)
                .draw()
                .or_plot(NAME)?;
            let x = |i: usize| i as f64 + 1.0;
            let line = |f: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
                (1..points.len()).map(|i| (x(i), f(i))).collect()
            };
            for sign in [1.0, -1.0] {
                chart
                    .draw_series(LineSeries::new(
                        line(&|i| sign * points[i].limit * MICRO),
                        FAIL_COLOR.mix(0.6).stroke_width(1),
                    ))
                    .or_plot(NAME)?;
                chart
                    .draw_series(LineSeries::new(
                        line(&|i| sign * points[i].ewma_limit * MICRO),
                        CHANNEL_COLORS[1].mix(0.5).stroke_width(1),
                    ))
                    .or_plot(NAME)?;
            }
            chart
                .draw_series(LineSeries::new(
                    [(0.5, 0.0), (n as f64 + 0.5, 0.0)],
                    AXIS_COLOR.stroke_width(1),
                ))
                .or_plot(NAME)?;
            chart
                .draw_series(LineSeries::new(
                    (0..points.len()).map(|i| (x(i), micro(points[i].ewma))),
                    CHANNEL_COLORS[1].stroke_width(2),
                ))
                .or_plot(NAME)?;
            chart
                .draw_series(
                    (0..points.len()).map(|i| {
                        Circle::new((x(i), micro(points[i].value)), 4, PASS_COLOR.filled())
                    }),
                )
                .or_plot(NAME)?;
            chart
                .draw_series(
                    (0..points.len())
                        .filter(|&i| points[i].out_of_control.is_some())
                        .map(|i| {
                            Circle::new(
                                (x(i), micro(points[i].value)),
                                8,
                                FAIL_COLOR.stroke_width(2),
                            )
                        }),
                )
                .or_plot(NAME)?;
        }
        draw_legend(
            &legend_area,
            &[
                (Mark::Dot(PASS_COLOR), "calibration".to_string()),
                (
                    Mark::Line(FAIL_COLOR),
                    "action limits, |En| = 1".to_string(),
                ),
                (
                    Mark::Line(CHANNEL_COLORS[1]),
                    "EWMA (0.2) and its 3-sigma limits".to_string(),
                ),
                (
                    Mark::Cross(FAIL_COLOR),
                    "ringed: out of control".to_string(),
                ),
            ],
            NAME,
        )?;
        root.present().or_plot(NAME)?;
    }
    Ok(buf)
}
