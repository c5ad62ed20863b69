//! The user models' fit (issue 25): each model's ΔAIC with its bootstrap
//! interval, and the plan's recovery confusion matrix as a heat map.

use std::ops::Range;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::draw::*;
// The pages' blue, not plotters' pure one.
use super::draw::BLUE;

/// One model's ΔAIC (AIC − the smallest AIC of the fit) and the 2.5–97.5 %
/// interval of its bootstrap resamples' ΔAIC (None without a bootstrap).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelDelta {
    pub label: String,
    pub delta_aic: f64,
    pub ci95: Option<(f64, f64)>,
    /// The model of smallest AIC.
    pub best: bool,
}

/// A ΔAIC axis on log₁₀(1 + Δ): ΔAIC is 0 for the best model and can reach
/// thousands for chance with many participants, while the differences that
/// decide (Burnham and Anderson's Δ ≤ 2, Δ > 10) are small. The map is
/// monotone and 0 stays 0.
#[derive(Clone)]
struct Log1p {
    max: f64,
    ticks: Vec<f64>,
}

impl Log1p {
    fn new(largest: f64) -> Log1p {
        let max = largest.max(10.0) * 1.15;
        let decades = (1.0 + max).log10();
        let mut ticks = vec![0.0];
        let mut power = 1.0;
        while power <= max {
            let steps: &[f64] = if decades <= 3.5 {
                &[1.0, 2.0, 5.0]
            } else {
                &[1.0]
            };
            ticks.extend(steps.iter().map(|s| s * power).filter(|&t| t <= max));
            power *= 10.0;
        }
        Log1p { max, ticks }
    }
}

impl Ranged for Log1p {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        // 0 (the best model) a marker's width in from the axis, not on it.
        let start = limit.0 + ZERO_INSET;
        let t = value.max(0.0).ln_1p() / self.max.ln_1p();
        start + ((limit.1 - start) as f64 * t + 1e-3).floor() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        0.0..self.max
    }
}

/// A ΔAIC as the plot writes it: one decimal, a true minus never needed
/// (ΔAIC ≥ 0).
fn delta(v: f64) -> String {
    format!("{v:.1}")
}

/// Pixels between the axis and ΔAIC = 0.
const ZERO_INSET: i32 = 10;
/// Height of one model's row (px).
const ROW: i32 = 34;
/// Width of the column of values right of the chart (px).
const VALUES: u32 = 190;

/// The models' fit: one row per model, its ΔAIC as a dot (a gold diamond
/// for the best) and the bootstrap's 95 % interval of ΔAIC as a bar, on a
/// log(1 + Δ) axis with the band Δ ≤ 2 shaded; the values in a column at
/// the right. `note` says whose answers (mode, participants, resamples).
pub fn model_fit(models: &[ModelDelta], resamples: usize, note: &str) -> String {
    const TITLE: &str = "User models fitted to the choices: ΔAIC";
    let shown: Vec<&ModelDelta> = models.iter().filter(|m| plottable(m.delta_aic)).collect();
    if shown.is_empty() {
        return no_data(
            TITLE,
            300,
            "Each user model's ΔAIC with its bootstrap interval appears here once valid participants have answered.",
        );
    }
    let desc = describe_fit(&shown, resamples);
    let plot = FitPlot::new(shown, note);
    render(
        plot.height,
        &format!("{TITLE}: each model's ΔAIC and its 95 % bootstrap interval"),
        &desc,
        |root| {
            title_and_legend(
                root,
                TITLE,
                &[
                    (Marker::Dot(BLUE), "ΔAIC of the fit".to_string()),
                    (Marker::Diamond(GOLD), "best by AIC (ΔAIC 0)".to_string()),
                    (
                        Marker::Line(INK),
                        format!("95 % bootstrap interval ({resamples} resamples)"),
                    ),
                ],
            )?;
            let mut chart = plot.chart(root)?;
            let vx = plot.draw_values_heading(root, &chart)?;
            for (i, m) in plot.shown.iter().enumerate() {
                plot.draw_model(root, &mut chart, vx, i, m)?;
            }
            draw_notes(root, plot.height, &plot.notes)
        },
    )
}

/// `m`'s bootstrap interval as drawn: both ends plottable, in order, and
/// no lower than 0; None where there is none to draw.
fn interval_of(m: &ModelDelta) -> Option<(f64, f64)> {
    m.ci95
        .filter(|&(a, b)| plottable(a) && plottable(b))
        .map(|(a, b)| (a.min(b).max(0.0), a.max(b).max(0.0)))
}

/// The interval as the values' column writes it.
fn interval_text(m: &ModelDelta) -> String {
    match interval_of(m) {
        Some((a, b)) => format!("[{}, {}]", delta(a), delta(b)),
        None => "no interval".to_string(),
    }
}

/// The plot's description: each shown model's ΔAIC and interval as text.
fn describe_fit(shown: &[&ModelDelta], resamples: usize) -> String {
    format!(
        "ΔAIC of each model (AIC minus the smallest AIC) with the 2.5 to 97.5 % interval of {resamples} bootstrap resamples. {}",
        shown
            .iter()
            .map(|m| {
                let ci = match interval_of(m) {
                    Some((a, b)) => format!("interval {} to {}", delta(a), delta(b)),
                    None => "no interval".to_string(),
                };
                format!(
                    "{}: ΔAIC {}, {ci}{}.",
                    m.label,
                    delta(m.delta_aic),
                    if m.best { ", best by AIC" } else { "" }
                )
            })
            .collect::<Vec<_>>()
            .join(" ")
    )
}

/// Notes at the bottom left of a plot `height` high, one line each.
fn draw_notes(root: &Area, height: u32, notes: &[String]) -> Drawn {
    for (n, line) in notes.iter().enumerate() {
        root.draw(&Text::new(
            line.clone(),
            (
                16,
                height as i32 - 8 - 16 * (notes.len() as i32 - 1 - n as i32),
            ),
            anchored(font(12.0, MUTED), HPos::Left, VPos::Bottom),
        ))?;
    }
    Ok(())
}

/// The fit plot's chart: ΔAIC along x, one row per model up y.
type FitChart<'b> = ChartContext<'b, SVGBackend<'b>, Cartesian2d<Log1p, Ticked>>;

/// The fit plot's models and layout, worked out before drawing.
struct FitPlot<'m> {
    /// The models with a plottable ΔAIC, the first drawn at the top.
    shown: Vec<&'m ModelDelta>,
    axis: Log1p,
    /// Width of the models' names left of the chart (px).
    label_w: u32,
    notes: [String; 2],
    /// Space above the chart: title, legend and the values' heading.
    top: u32,
    height: u32,
}

impl<'m> FitPlot<'m> {
    fn new(shown: Vec<&'m ModelDelta>, note: &str) -> FitPlot<'m> {
        let largest = shown
            .iter()
            .map(|m| interval_of(m).map_or(m.delta_aic, |(_, b)| b.max(m.delta_aic)))
            .fold(0.0, f64::max);
        let axis = Log1p::new(largest);
        let k = shown.len();
        let label_w = shown
            .iter()
            .map(|m| text_width(&m.label, 14.0))
            .fold(0.0, f64::max)
            .clamp(60.0, 200.0) as u32
            + 24;
        let notes = [
            note.to_string(),
            "Shaded: ΔAIC ≤ 2, substantial support (Burnham and Anderson); past 10, essentially none."
                .to_string(),
        ];
        let plot_h = ROW as u32 * k as u32;
        // Under the legend, room for the values' column heading.
        let top = TOP_WITH_LEGEND + 16;
        let height = top + plot_h + 56 + 8 + 16 * notes.len() as u32;
        FitPlot {
            shown,
            axis,
            label_w,
            notes,
            top,
            height,
        }
    }

    /// The row of model `i` on the y axis (the first model at the top).
    fn row_y(&self, i: usize) -> f64 {
        (self.shown.len() - 1 - i) as f64
    }

    /// The chart with the band ΔAIC ≤ 2 shaded under its mesh, the models'
    /// names as the y axis' labels.
    fn chart<'b>(
        &self,
        root: &Area<'b>,
    ) -> Result<FitChart<'b>, DrawingAreaErrorKind<std::io::Error>> {
        let k = self.shown.len();
        let mut chart = ChartBuilder::on(root)
            .margin_top(self.top)
            .margin_left(8)
            .margin_right(VALUES)
            .margin_bottom(8 + 16 * self.notes.len() as u32)
            .x_label_area_size(56)
            .y_label_area_size(self.label_w)
            .build_cartesian_2d(
                self.axis.clone(),
                Ticked {
                    range: -0.5..k as f64 - 0.5,
                    ticks: (0..k).map(|i| i as f64).collect(),
                },
            )?;
        let tick = |v: &f64| number(*v);
        let name = |v: &f64| {
            let i = k as i64 - 1 - v.round() as i64;
            usize::try_from(i)
                .ok()
                .and_then(|i| self.shown.get(i))
                .map_or(String::new(), |m| m.label.clone())
        };
        chart.draw_series(std::iter::once(Rectangle::new(
            [(0.0, -0.5), (2.0, k as f64 - 0.5)],
            NOTE.filled(),
        )))?;
        house_mesh(chart.configure_mesh().disable_y_mesh())
            .x_label_formatter(&tick)
            .y_label_formatter(&name)
            .x_desc("ΔAIC = AIC − smallest AIC (log scale of 1 + ΔAIC)")
            .draw()?;
        Ok(chart)
    }

    /// The values' column heading right of the chart; returns the column's x.
    fn draw_values_heading(
        &self,
        root: &Area,
        chart: &FitChart,
    ) -> Result<i32, DrawingAreaErrorKind<std::io::Error>> {
        let k = self.shown.len();
        let (_, chart_top) = chart.backend_coord(&(0.0, k as f64 - 0.5));
        let (right, _) = chart.backend_coord(&(self.axis.max, 0.0));
        let vx = right + 16;
        root.draw(&Text::new(
            "ΔAIC [95 % interval]",
            (vx, chart_top - 6),
            anchored(bold(12.0, INK), HPos::Left, VPos::Bottom),
        ))?;
        Ok(vx)
    }

    /// Model `i`'s row: its interval as a bar with caps, its ΔAIC as a dot
    /// (a diamond for the best), its values in the column at `vx`.
    fn draw_model(
        &self,
        root: &Area,
        chart: &mut FitChart,
        vx: i32,
        i: usize,
        m: &ModelDelta,
    ) -> Drawn {
        let y = self.row_y(i);
        if let Some((a, b)) = interval_of(m) {
            let cap = 0.18;
            chart.draw_series(
                [
                    vec![(a, y), (b, y)],
                    vec![(a, y - cap), (a, y + cap)],
                    vec![(b, y - cap), (b, y + cap)],
                ]
                .into_iter()
                .map(|path| PathElement::new(path, INK.stroke_width(2))),
            )?;
        }
        if m.best {
            chart.draw_series(std::iter::once(diamond((m.delta_aic, y), GOLD)))?;
        } else {
            chart.draw_series(std::iter::once(Circle::new(
                (m.delta_aic, y),
                5,
                BLUE.filled(),
            )))?;
        }
        let (_, ty) = chart.backend_coord(&(0.0, y));
        root.draw(&Text::new(
            format!("{} {}", delta(m.delta_aic), interval_text(m)),
            (vx, ty),
            anchored(font(12.0, INK), HPos::Left, VPos::Center),
        ))
    }
}

/// The recovery of a plan: which model wins, by AIC, the studies simulated
/// from each model.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RecoveryMatrix {
    /// Rows: the generating models.
    pub generating: Vec<String>,
    /// Columns: the fitted models.
    pub winning: Vec<String>,
    /// rows × columns: the share (0…1) of a row's studies each column won.
    pub shares: Vec<Vec<f64>>,
    pub participants_per_condition: usize,
    pub lapse: f64,
    /// Simulated studies per row.
    pub studies: usize,
}

/// The recovery confusion matrix as a heat map: rows the generating model,
/// columns the model winning by AIC, each cell the share of the row's
/// simulated studies, written in it and shaded from white (0 %) to dark
/// blue (100 %), with the scale under it; the cells where the winner is
/// the generating model are outlined. A missing share shows "–".
pub fn recovery_matrix(m: &RecoveryMatrix) -> String {
    const TITLE: &str = "Model recovery";
    if m.generating.is_empty() || m.winning.is_empty() {
        return no_data(
            TITLE,
            300,
            "Which model wins, by AIC, the studies simulated from each user model appears here once the plan's recovery is computed.",
        );
    }
    let grid = Grid::new(m, TITLE);
    render(
        grid.height,
        &format!(
            "{}: the share of simulated studies each model wins, per generating model",
            grid.title
        ),
        &describe_recovery(m),
        |root| {
            grid.draw_headings(root)?;
            for i in 0..m.generating.len() {
                grid.draw_row(root, i)?;
            }
            grid.draw_scale(root)
        },
    )
}

/// The share of row `i`'s studies column `j` won, within 0…1; None where
/// it is missing or not finite.
fn share(m: &RecoveryMatrix, i: usize, j: usize) -> Option<f64> {
    m.shares
        .get(i)
        .and_then(|r| r.get(j))
        .copied()
        .filter(|s| s.is_finite())
        .map(|s| s.clamp(0.0, 1.0))
}

fn percent(s: f64) -> String {
    format!("{:.0} %", 100.0 * s)
}

/// The matrix' description: the setting, then every row's shares as text.
fn describe_recovery(m: &RecoveryMatrix) -> String {
    format!(
        "{} simulated studies per generating model (rows), each with {} participants per condition answering with lapse rate {}; each cell is the share of a row's studies won by the column's model (smallest AIC). {}",
        m.studies,
        m.participants_per_condition,
        number(m.lapse),
        m.generating
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let cells = m
                    .winning
                    .iter()
                    .enumerate()
                    .map(|(j, c)| match share(m, i, j) {
                        Some(s) => format!("{c} {}", percent(s)),
                        None => format!("{c} missing"),
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                format!("Data from {r}: {cells}.")
            })
            .collect::<Vec<_>>()
            .join(" ")
    )
}

/// The title of the rows' labels.
const ROWS_TITLE: &str = "Generating model";
/// Height of a cell of the matrix (px).
const CELL_H: i32 = 40;

/// The matrix' layout, worked out before drawing: the cells' size, the
/// wrapped column headers and where the grid starts and ends.
struct Grid<'m> {
    m: &'m RecoveryMatrix,
    title: String,
    cols: usize,
    /// The grid's left edge (px), right of the rows' labels.
    left: i32,
    cell_w: i32,
    headers: Vec<Vec<String>>,
    grid_top: i32,
    grid_bottom: i32,
    height: u32,
}

impl<'m> Grid<'m> {
    fn new(m: &'m RecoveryMatrix, title: &str) -> Grid<'m> {
        let title = format!(
            "{title}: {} participants per condition, ε = {}",
            m.participants_per_condition,
            number(m.lapse)
        );
        let cols = m.winning.len();
        let row_label_w = m
            .generating
            .iter()
            .map(|r| text_width(r, 14.0))
            .fold(text_width(ROWS_TITLE, 14.0), f64::max)
            .clamp(60.0, 200.0) as i32;
        let left = 16 + row_label_w + 12;
        let cell_w = ((WIDTH as i32 - left - 24) / cols as i32).clamp(40, 96);
        let max_chars = ((cell_w - 4) as f64 / (12.0 * CHAR_EM)).floor() as usize;
        let headers: Vec<Vec<String>> = m.winning.iter().map(|s| wrap(s, max_chars)).collect();
        let header_lines = headers.iter().map(Vec::len).max().unwrap_or(1) as i32;
        let grid_top = 48 + 40 + header_lines * 15 + 8;
        let grid_bottom = grid_top + m.generating.len() as i32 * CELL_H;
        let height = (grid_bottom + 64) as u32;
        Grid {
            m,
            title,
            cols,
            left,
            cell_w,
            headers,
            grid_top,
            grid_bottom,
            height,
        }
    }

    /// The title, what a cell is, both axes' titles and the column headers.
    fn draw_headings(&self, root: &Area) -> Drawn {
        let (left, cell_w, grid_top) = (self.left, self.cell_w, self.grid_top);
        let grid_w = cell_w * self.cols as i32;
        title(root, &self.title)?;
        root.draw(&Text::new(
            format!(
                "Share of {} simulated studies per row won by each model (smallest AIC)",
                self.m.studies
            ),
            (WIDTH as i32 / 2, 48),
            anchored(font(12.0, MUTED), HPos::Center, VPos::Center),
        ))?;
        root.draw(&Text::new(
            "Model winning by AIC",
            (left + grid_w / 2, 72),
            anchored(font(14.0, INK), HPos::Center, VPos::Center),
        ))?;
        column_headers(root, ROWS_TITLE, &self.headers, (left, cell_w, grid_top))
    }

    /// Row `i`: its label, then each cell shaded with its share, outlined in
    /// gold where the column is the row's own model.
    fn draw_row(&self, root: &Area, i: usize) -> Drawn {
        let row = &self.m.generating[i];
        let y = self.grid_top + CELL_H * i as i32;
        let cells = (0..self.cols).map(|j| {
            let (fill, ink, text) = match share(self.m, i, j) {
                Some(s) => {
                    let (fill, ink) = blue_shade(s);
                    (fill, if s == 0.0 { MUTED } else { ink }, percent(s))
                }
                None => (PAPER, MUTED, "\u{2013}".to_string()),
            };
            let own = self.m.winning.get(j) == Some(row);
            let outline = if own {
                GOLD.stroke_width(3)
            } else {
                BORDER.stroke_width(1)
            };
            (fill, ink, text, outline)
        });
        grid_row(root, row, (self.left, y, self.cell_w, CELL_H), cells)
    }

    /// The scale under the grid, and what the outline means.
    fn draw_scale(&self, root: &Area) -> Drawn {
        let ly = self.grid_bottom + 30;
        let swatches: Vec<_> = (0..=4)
            .map(|step| {
                let s = step as f64 / 4.0;
                let (fill, ink) = blue_shade(s);
                (fill, if s == 0.0 { MUTED } else { ink }, percent(s))
            })
            .collect();
        let caption = "Share of the row's studies:";
        let x = swatch_scale(root, (self.left, ly), caption, &swatches, 44)? + 16;
        root.draw(&Rectangle::new(
            [(x, ly - 9), (x + 18, ly + 9)],
            GOLD.stroke_width(3),
        ))?;
        root.draw(&Text::new(
            "recovered",
            (x + 26, ly),
            anchored(font(12.0, MUTED), HPos::Left, VPos::Center),
        ))
    }
}
