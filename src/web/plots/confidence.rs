//! Figs. 3–4: the confidence score of each condition.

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
struct Drawn {
    lower: f64,
    upper: f64,
    clipped_lower: bool,
    clipped_upper: bool,
}

fn clip((a, b): (f64, f64), (lo, hi): (f64, f64)) -> Drawn {
    Drawn {
        lower: a.max(lo),
        upper: b.min(hi),
        clipped_lower: a < lo,
        clipped_upper: b > hi,
    }
}

/// Figs. 3–4: the mean confidence score of each condition as a bar from zero
/// with its 95 % CI as whiskers and n under the label. The axis fits the data
/// and includes zero; intervals are drawn within `range`, the possible range
/// of the measure (−30…30 for a participant's total over six questions),
/// and a clipped end is marked and said so.
pub fn confidence_by_condition(points: &[ConditionPoint], range: (f64, f64)) -> String {
    const TITLE: &str = "Confidence score by condition";
    let ci_of = |p: &ConditionPoint| {
        p.ci.filter(|&(a, b)| plottable(a) && plottable(b))
            .map(|(a, b)| clip((a.min(b), a.max(b)), range))
    };
    if !points.iter().any(|p| plottable(p.mean)) {
        return no_data(
            TITLE,
            300,
            "The mean confidence score of each condition (points) appears here once answers arrive.",
        );
    }
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for p in points.iter().filter(|p| plottable(p.mean)) {
        let (a, b) = ci_of(p).map_or((p.mean, p.mean), |d| (d.lower, d.upper));
        lo = lo.min(p.mean).min(a);
        hi = hi.max(p.mean).max(b);
    }
    // Room for the value labels on each side that has data, so that no
    // label leaves the plotting area (for the condition names below it or
    // the title above).
    let (lo, hi) = if hi - lo < 1e-9 {
        (-1.0, 1.0)
    } else {
        let pad = (hi - lo) * LABEL_ROOM / (PLOT_HEIGHT - 2.0 * LABEL_ROOM);
        (
            if lo < 0.0 { lo - pad } else { 0.0 },
            if hi > 0.0 { hi + pad } else { 0.0 },
        )
    };
    let desc = points
        .iter()
        .map(|p| {
            let mean = if plottable(p.mean) {
                format!("mean {} points", number(p.mean))
            } else {
                "no mean".to_string()
            };
            let ci = match (p.ci, ci_of(p)) {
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
        .join(" ");

    let k = points.len();
    let (left, right) = (72u32, 24u32);
    let slot = (WIDTH - left - right - 16) as f64 / k as f64;
    // A label's line fits its slot with a gap to the next (14 px text).
    let max_chars = ((slot - 8.0) / (14.0 * CHAR_EM)).floor() as usize;
    let labels: Vec<Vec<String>> = points.iter().map(|p| wrap(&p.label, max_chars)).collect();
    let lines = labels.iter().map(Vec::len).max().unwrap_or(1) as u32;
    let bottom = 10 + lines * 16 + 16 + 30;
    let any_missing = points
        .iter()
        .any(|p| plottable(p.mean) && ci_of(p).is_none());
    let any_clipped = points
        .iter()
        .filter(|p| plottable(p.mean))
        .filter_map(ci_of)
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
    let note_lines = notes.len() as u32;
    let height = TOP + PLOT_HEIGHT as u32 + bottom + 8 + 16 * note_lines;

    render(
        height,
        &format!("{TITLE}: mean and 95 % confidence interval per condition"),
        &desc,
        |root| {
            title(root, TITLE)?;
            let mut chart = ChartBuilder::on(root)
                .margin_top(TOP)
                .margin_left(16)
                .margin_right(right)
                .margin_bottom(8 + 16 * note_lines)
                .x_label_area_size(bottom)
                .y_label_area_size(left)
                .build_cartesian_2d(
                    Ticked {
                        range: -0.5..k as f64 - 0.5,
                        ticks: (0..k).map(|i| i as f64).collect(),
                    },
                    lo..hi,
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
            for (i, p) in points.iter().enumerate() {
                let x = i as f64;
                let (bx, by) = chart.backend_coord(&(x, lo));
                for (l, line) in labels[i].iter().enumerate() {
                    root.draw(&Text::new(
                        line.clone(),
                        (bx, by + 10 + 16 * l as i32),
                        anchored(font(14.0, INK), HPos::Center, VPos::Top),
                    ))?;
                }
                root.draw(&Text::new(
                    format!("n = {}", p.n),
                    (bx, by + 12 + 16 * lines as i32),
                    anchored(font(12.0, MUTED), HPos::Center, VPos::Top),
                ))?;
                if !plottable(p.mean) {
                    let (zx, zy) = chart.backend_coord(&(x, 0.0));
                    root.draw(&Text::new(
                        "no mean",
                        (zx, zy - 4),
                        anchored(font(12.0, MUTED), HPos::Center, VPos::Bottom),
                    ))?;
                    continue;
                }
                let ci = ci_of(p);
                let fill = if ci.is_some() { BLUE } else { GREY };
                // At most 90 px wide, however few the conditions.
                let half = 0.3f64.min(45.0 / slot);
                let cap = half * 0.3;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - half, 0.0), (x + half, p.mean)],
                    fill.mix(0.85).filled(),
                )))?;
                let (top, bottom_end) = match ci {
                    Some(d) => {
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
                        (b.max(p.mean), a.min(p.mean))
                    }
                    None => (p.mean, p.mean),
                };
                // The mean's value past the bar's end (past the whisker's
                // and any triangle), and under it "CI n/a" when there is
                // no interval: two short lines, never wider than a slot.
                let mut value_lines = vec![format!("{:.1}", p.mean).replace('-', "\u{2212}")];
                if ci.is_none() {
                    value_lines.push("CI n/a".into());
                }
                let up = p.mean >= 0.0;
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
            }
            for (k, note) in notes.iter().enumerate() {
                root.draw(&Text::new(
                    note.clone(),
                    (
                        16,
                        height as i32 - 8 - 16 * (note_lines as i32 - 1 - k as i32),
                    ),
                    anchored(font(12.0, MUTED), HPos::Left, VPos::Bottom),
                ))?;
            }
            Ok(())
        },
    )
}
