//! Figs. 3–4: the confidence score of each condition.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::draw::*;
// The pages' blue, not plotters' pure one.
use super::draw::BLUE;

/// One condition's mean confidence score with its 95 % confidence interval
/// (Figs. 3–4). `ci` is `None` where the interval is not computable (n < 2,
/// zero variance): the mean is drawn and marked as such.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionPoint {
    pub label: String,
    /// Points (a participant's total is −30…30, an answer's −5…5).
    pub mean: f64,
    pub ci: Option<(f64, f64)>,
    pub n: usize,
}

/// Pixels kept beyond the data on a side of the axis that has data: room
/// for the value label (two lines of 12 px) past a bar or whisker.
const LABEL_ROOM: f64 = 40.0;
/// Height of the plotting area (px).
const PLOT_HEIGHT: f64 = 300.0;

/// An interval drawn within the possible range `lo..=hi` of the measure: a t
/// interval of a bounded score can reach past its bounds (few participants,
/// much spread), where no mean could be; the part past them is not drawn
/// and the clipped end is marked.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Interval {
    lower: f64,
    upper: f64,
    clipped_lower: bool,
    clipped_upper: bool,
}

fn clip((a, b): (f64, f64), (lo, hi): (f64, f64)) -> Interval {
    Interval {
        lower: a.max(lo),
        upper: b.min(hi),
        clipped_lower: a < lo,
        clipped_upper: b > hi,
    }
}

/// The chart of the plot: conditions along x, the mean score up y.
type Chart<'b> = ChartContext<'b, SVGBackend<'b>, Cartesian2d<Ticked, RangedCoordf64>>;

/// Width of the y axis' label area, and the margin right of the chart (px).
const LEFT: u32 = 72;
const RIGHT: u32 = 24;

/// Figs. 3–4: the mean confidence score of each condition as a bar from zero
/// with its 95 % CI as whiskers and n under the label. The axis fits the data
/// and includes zero; intervals are drawn within `range`, the possible range
/// of the measure (−30…30 for a participant's total over six questions),
/// and a clipped end is marked and said so.
pub fn confidence_by_condition(points: &[ConditionPoint], range: (f64, f64)) -> String {
    const TITLE: &str = "Confidence score by condition";
    if !points.iter().any(|p| plottable(p.mean)) {
        return no_data(
            TITLE,
            300,
            "The mean confidence score of each condition (points) appears here once answers arrive.",
        );
    }
    let plot = Plot::new(points, range);
    render(
        plot.height,
        &format!("{TITLE}: mean and 95 % confidence interval per condition"),
        &describe(points, range),
        |root| {
            title(root, TITLE)?;
            let mut chart = plot.chart(root)?;
            for (i, p) in points.iter().enumerate() {
                plot.draw_condition(root, &mut chart, i, p)?;
            }
            plot.draw_notes(root)
        },
    )
}

/// `p`'s interval as drawn: both ends plottable, in order, clipped to the
/// possible `range`; None where there is none to draw.
fn interval_of(p: &ConditionPoint, range: (f64, f64)) -> Option<Interval> {
    p.ci.filter(|&(a, b)| plottable(a) && plottable(b))
        .map(|(a, b)| clip((a.min(b), a.max(b)), range))
}

/// The plot's description: each condition's mean, its interval (and where
/// it is drawn cut) and n, as text for those who cannot see the bars.
fn describe(points: &[ConditionPoint], range: (f64, f64)) -> String {
    points
        .iter()
        .map(|p| {
            let mean = if plottable(p.mean) {
                format!("mean {} points", number(p.mean))
            } else {
                "no mean".to_string()
            };
            let ci = match (p.ci, interval_of(p, range)) {
                (Some((a, b)), Some(d)) => {
                    let mut s = format!("95 % CI {} to {}", number(a.min(b)), number(a.max(b)));
                    if d.clipped_lower {
                        s.push_str(&format!(
                            " (drawn from {}, the lowest possible)",
                            number(range.0)
                        ));
                    }
                    if d.clipped_upper {
                        s.push_str(&format!(
                            " (drawn to {}, the highest possible)",
                            number(range.1)
                        ));
                    }
                    s
                }
                _ => "CI not computable".to_string(),
            };
            format!("{}: {mean}, {ci}, n = {}.", p.label, p.n)
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The notes under the chart: what bars and whiskers are, and a line each
/// when some interval is missing or cut at the possible scores.
fn notes(points: &[ConditionPoint], range: (f64, f64)) -> Vec<String> {
    let any_missing = points
        .iter()
        .any(|p| plottable(p.mean) && interval_of(p, range).is_none());
    let any_clipped = points
        .iter()
        .filter(|p| plottable(p.mean))
        .filter_map(|p| interval_of(p, range))
        .any(|d| d.clipped_lower || d.clipped_upper);
    let mut notes = vec!["Bars: mean; whiskers: 95 % confidence interval.".to_string()];
    if any_missing {
        notes.push("Grey bar: interval not computable (CI n/a).".into());
    }
    if any_clipped {
        notes.push(format!(
            "Intervals are drawn within the possible scores, {} to {}; a triangle marks an end cut there.",
            number(range.0),
            number(range.1)
        ));
    }
    notes
}

/// The value axis `lo..hi`: every plotted mean and drawn interval, and zero.
fn value_axis(points: &[ConditionPoint], range: (f64, f64)) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for p in points.iter().filter(|p| plottable(p.mean)) {
        let (a, b) = interval_of(p, range).map_or((p.mean, p.mean), |d| (d.lower, d.upper));
        lo = lo.min(p.mean).min(a);
        hi = hi.max(p.mean).max(b);
    }
    // Room for the value labels on each side that has data, so that no
    // label leaves the plotting area (for the condition names below it or
    // the title above).
    if hi - lo < 1e-9 {
        (-1.0, 1.0)
    } else {
        let pad = (hi - lo) * LABEL_ROOM / (PLOT_HEIGHT - 2.0 * LABEL_ROOM);
        (
            if lo < 0.0 { lo - pad } else { 0.0 },
            if hi > 0.0 { hi + pad } else { 0.0 },
        )
    }
}

/// The plot's data and layout, worked out before drawing: the axis, one
/// slot per condition with its wrapped label, the notes and the height.
struct Plot<'p> {
    points: &'p [ConditionPoint],
    range: (f64, f64),
    lo: f64,
    hi: f64,
    /// Width of one condition's slot (px).
    slot: f64,
    labels: Vec<Vec<String>>,
    /// Lines of the longest label.
    lines: u32,
    /// Height of the area under the chart: labels, n and the axis title.
    bottom: u32,
    notes: Vec<String>,
    height: u32,
}

impl<'p> Plot<'p> {
    fn new(points: &'p [ConditionPoint], range: (f64, f64)) -> Plot<'p> {
        let (lo, hi) = value_axis(points, range);
        let k = points.len();
        let slot = (WIDTH - LEFT - RIGHT - 16) as f64 / k as f64;
        // A label's line fits its slot with a gap to the next (14 px text).
        let max_chars = ((slot - 8.0) / (14.0 * CHAR_EM)).floor() as usize;
        let labels: Vec<Vec<String>> = points.iter().map(|p| wrap(&p.label, max_chars)).collect();
        let lines = labels.iter().map(Vec::len).max().unwrap_or(1) as u32;
        let bottom = 10 + lines * 16 + 16 + 30;
        let notes = notes(points, range);
        let height = TOP + PLOT_HEIGHT as u32 + bottom + 8 + 16 * notes.len() as u32;
        Plot {
            points,
            range,
            lo,
            hi,
            slot,
            labels,
            lines,
            bottom,
            notes,
            height,
        }
    }

    fn note_lines(&self) -> u32 {
        self.notes.len() as u32
    }

    /// The chart with its mesh, axis titles and the line at zero.
    fn chart<'b>(
        &self,
        root: &Area<'b>,
    ) -> Result<Chart<'b>, DrawingAreaErrorKind<std::io::Error>> {
        let k = self.points.len();
        let mut chart = ChartBuilder::on(root)
            .margin_top(TOP)
            .margin_left(16)
            .margin_right(RIGHT)
            .margin_bottom(8 + 16 * self.note_lines())
            .x_label_area_size(self.bottom)
            .y_label_area_size(LEFT)
            .build_cartesian_2d(
                Ticked {
                    range: -0.5..k as f64 - 0.5,
                    ticks: (0..k).map(|i| i as f64).collect(),
                },
                self.lo..self.hi,
            )?;
        let tick = |v: &f64| number(*v);
        let blank = |_: &f64| String::new();
        house_mesh(chart.configure_mesh().disable_x_mesh())
            .x_label_formatter(&blank)
            .y_label_formatter(&tick)
            .y_desc("Mean confidence score (points)")
            .x_desc("Condition")
            .draw()?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(-0.5, 0.0), (k as f64 - 0.5, 0.0)],
            INK.stroke_width(1),
        )))?;
        Ok(chart)
    }

    /// Condition `i`: its label and n under the axis, then its bar, interval
    /// and value, or "no mean" at zero.
    fn draw_condition(
        &self,
        root: &Area,
        chart: &mut Chart,
        i: usize,
        p: &ConditionPoint,
    ) -> Drawn {
        let x = i as f64;
        let (bx, by) = chart.backend_coord(&(x, self.lo));
        for (l, line) in self.labels[i].iter().enumerate() {
            root.draw(&Text::new(
                line.clone(),
                (bx, by + 10 + 16 * l as i32),
                anchored(font(14.0, INK), HPos::Center, VPos::Top),
            ))?;
        }
        root.draw(&Text::new(
            format!("n = {}", p.n),
            (bx, by + 12 + 16 * self.lines as i32),
            anchored(font(12.0, MUTED), HPos::Center, VPos::Top),
        ))?;
        if !plottable(p.mean) {
            let (zx, zy) = chart.backend_coord(&(x, 0.0));
            return root.draw(&Text::new(
                "no mean",
                (zx, zy - 4),
                anchored(font(12.0, MUTED), HPos::Center, VPos::Bottom),
            ));
        }
        let ci = interval_of(p, self.range);
        let (top, bottom_end) = self.draw_bar(root, chart, x, p.mean, ci)?;
        draw_value(root, chart, x, p.mean, ci.is_none(), (top, bottom_end))
    }

    /// The bar from zero to `mean` (blue, grey without an interval) and the
    /// interval's whiskers, a triangle at a cut end; returns the values of
    /// the drawing's top and bottom end, where the value label goes.
    fn draw_bar(
        &self,
        root: &Area,
        chart: &mut Chart,
        x: f64,
        mean: f64,
        ci: Option<Interval>,
    ) -> Result<(f64, f64), DrawingAreaErrorKind<std::io::Error>> {
        let fill = if ci.is_some() { BLUE } else { GREY };
        // At most 90 px wide, however few the conditions.
        let half = 0.3f64.min(45.0 / self.slot);
        let cap = half * 0.3;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(x - half, 0.0), (x + half, mean)],
            fill.mix(0.85).filled(),
        )))?;
        let Some(d) = ci else {
            return Ok((mean, mean));
        };
        let (a, b) = (d.lower, d.upper);
        chart.draw_series(
            std::iter::once(vec![(x, a), (x, b)])
                .chain((!d.clipped_lower).then(|| vec![(x - cap, a), (x + cap, a)]))
                .chain((!d.clipped_upper).then(|| vec![(x - cap, b), (x + cap, b)]))
                .map(|path| PathElement::new(path, INK.stroke_width(2))),
        )?;
        // A cut end: a triangle pointing on, past the range.
        for (end, up) in [(b, true), (a, false)]
            .into_iter()
            .filter(|&(_, up)| if up { d.clipped_upper } else { d.clipped_lower })
        {
            let (ex, ey) = chart.backend_coord(&(x, end));
            let s = if up { -1 } else { 1 };
            root.draw(&Polygon::new(
                vec![(ex - 6, ey), (ex + 6, ey), (ex, ey + 7 * s)],
                INK.filled(),
            ))?;
        }
        Ok((b.max(mean), a.min(mean)))
    }

    /// The notes, one line each, at the bottom left.
    fn draw_notes(&self, root: &Area) -> Drawn {
        let note_lines = self.note_lines();
        for (k, note) in self.notes.iter().enumerate() {
            root.draw(&Text::new(
                note.clone(),
                (
                    16,
                    self.height as i32 - 8 - 16 * (note_lines as i32 - 1 - k as i32),
                ),
                anchored(font(12.0, MUTED), HPos::Left, VPos::Bottom),
            ))?;
        }
        Ok(())
    }
}

/// The mean's value past the bar's end (past the whisker's and any
/// triangle: `ends` are the drawing's top and bottom), and under it "CI n/a"
/// when there is no interval: two short lines, never wider than a slot.
fn draw_value(
    root: &Area,
    chart: &Chart,
    x: f64,
    mean: f64,
    no_interval: bool,
    (top, bottom_end): (f64, f64),
) -> Drawn {
    let mut value_lines = vec![format!("{:.1}", mean).replace('-', "\u{2212}")];
    if no_interval {
        value_lines.push("CI n/a".into());
    }
    let up = mean >= 0.0;
    let (vx, vy) = chart.backend_coord(&(x, if up { top } else { bottom_end }));
    let gap = 10;
    for (k, line) in value_lines.into_iter().enumerate() {
        let offset = gap + 14 * k as i32;
        let (y, v) = if up {
            // Upwards: the value nearest the bar, the note above.
            (vy - offset, VPos::Bottom)
        } else {
            (vy + offset, VPos::Top)
        };
        root.draw(&Text::new(
            line,
            (vx, y),
            anchored(font(12.0, INK), HPos::Center, v),
        ))?;
    }
    Ok(())
}
