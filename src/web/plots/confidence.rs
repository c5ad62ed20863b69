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

/// Figs. 3–4: the mean confidence score of each condition as a bar from zero
/// with its 95 % CI as whiskers and n under the label. The axis fits the data
/// and includes zero.
pub fn confidence_by_condition(points: &[ConditionPoint]) -> String {
    const TITLE: &str = "Confidence score by condition";
    let ci_of = |p: &ConditionPoint| {
        p.ci.filter(|&(a, b)| plottable(a) && plottable(b))
            .map(|(a, b)| (a.min(b), a.max(b)))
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
        let (a, b) = ci_of(p).unwrap_or((p.mean, p.mean));
        lo = lo.min(p.mean).min(a);
        hi = hi.max(p.mean).max(b);
    }
    let (lo, hi) = axis_with_zero(lo, hi);
    let desc = points
        .iter()
        .map(|p| {
            let mean = if plottable(p.mean) {
                format!("mean {} points", number(p.mean))
            } else {
                "no mean".to_string()
            };
            let ci = match ci_of(p) {
                Some((a, b)) => format!("95 % CI {} to {}", number(a), number(b)),
                None => "CI not computable".to_string(),
            };
            format!("{}: {mean}, {ci}, n = {}.", p.label, p.n)
        })
        .collect::<Vec<_>>()
        .join(" ");

    let k = points.len();
    let (left, right) = (72u32, 24u32);
    let slot = (WIDTH - left - right - 16) as f64 / k as f64;
    let max_chars = (slot / (13.0 * CHAR_EM)).floor() as usize;
    let labels: Vec<Vec<String>> = points.iter().map(|p| wrap(&p.label, max_chars)).collect();
    let lines = labels.iter().map(Vec::len).max().unwrap_or(1) as u32;
    let bottom = 10 + lines * 16 + 16 + 30;
    let height = TOP + 300 + bottom + 24;
    let any_missing = points
        .iter()
        .any(|p| plottable(p.mean) && ci_of(p).is_none());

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
                .margin_bottom(24)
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
                    Some((a, b)) => {
                        chart.draw_series(
                            [
                                vec![(x, a), (x, b)],
                                vec![(x - cap, a), (x + cap, a)],
                                vec![(x - cap, b), (x + cap, b)],
                            ]
                            .into_iter()
                            .map(|path| PathElement::new(path, INK.stroke_width(2))),
                        )?;
                        (b.max(p.mean), a.min(p.mean))
                    }
                    None => (p.mean, p.mean),
                };
                let mut value = format!("{:.1}", p.mean).replace('-', "\u{2212}");
                if ci.is_none() {
                    value.push_str(" (CI n/a)");
                }
                let (vx, vy) = if p.mean >= 0.0 {
                    let (vx, vy) = chart.backend_coord(&(x, top));
                    (vx, vy - 6)
                } else {
                    let (vx, vy) = chart.backend_coord(&(x, bottom_end));
                    (vx, vy + 6)
                };
                let v = if p.mean >= 0.0 {
                    VPos::Bottom
                } else {
                    VPos::Top
                };
                root.draw(&Text::new(
                    value,
                    (vx, vy),
                    anchored(font(12.0, INK), HPos::Center, v),
                ))?;
            }
            let note = if any_missing {
                "Bars: mean; whiskers: 95 % confidence interval. Grey bar: interval not computable (CI n/a)."
            } else {
                "Bars: mean; whiskers: 95 % confidence interval."
            };
            root.draw(&Text::new(
                note,
                (16, height as i32 - 8),
                anchored(font(12.0, MUTED), HPos::Left, VPos::Bottom),
            ))?;
            Ok(())
        },
    )
}
