//! The helpful environments against the answers' scores.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::draw::*;
// The pages' blue, not plotters' pure one.
use super::draw::BLUE;

/// A deterministic offset in [-1, 1) from `index` and `salt` (SplitMix64),
/// so that the same data always jitters the same way.
pub(super) fn jitter(index: usize, salt: u64) -> f64 {
    let mut z = (index as u64)
        .wrapping_mul(2)
        .wrapping_add(salt)
        .wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// How far (in data units) a point may be moved by jitter: well under half
/// the distance between two integers, so neighbours stay apart.
pub(super) const JITTER: f64 = 0.3;

/// Dots drawn at one (helpful, score) value at most: past this many the
/// jittered cloud is solid anyway, and 10,000 participants' 60,000 answers
/// would otherwise make a 6 MB page.
pub(super) const MAX_DOTS_PER_VALUE: usize = 40;

/// Helpful environments of an answer (x, count) against its confidence score
/// (y, points): one jittered dot per answer (at most
/// [`MAX_DOTS_PER_VALUE`] at one value, the first ones given), and the
/// per-(condition, question) cell means as diamonds.
pub fn helpful_vs_score(points: &[(i64, i64)], cell_means: &[(f64, f64)]) -> String {
    const TITLE: &str = "Helpful environments and confidence score";
    let means: Vec<(f64, f64)> = cell_means
        .iter()
        .copied()
        .filter(|&(x, y)| plottable(x) && plottable(y))
        .collect();
    let (answers, drawn) = answers_of(points);
    let answer_legend = if drawn.len() < answers.len() {
        format!(
            "answer (n = {}, jittered, \u{2264} {MAX_DOTS_PER_VALUE} shown per value)",
            answers.len()
        )
    } else {
        format!("answer (n = {}, jittered)", answers.len())
    };
    if answers.is_empty() && means.is_empty() {
        return no_data(
            TITLE,
            300,
            "Each answer's helpful environments (count) against its confidence score (points) appears here once answers arrive.",
        );
    }
    let axes = Axes::fitting(&answers, &means);
    let desc = format!(
        "{} answers and {} cell means. Cell means (helpful environments, confidence score): {}.",
        answers.len(),
        means.len(),
        means
            .iter()
            .map(|(x, y)| format!("({}, {})", number(*x), number(*y)))
            .collect::<Vec<_>>()
            .join(", ")
    );

    render(
        480,
        &format!(
            "{TITLE}: one dot per answer, diamonds for the mean of each condition and question"
        ),
        &desc,
        |root| {
            title_and_legend(
                root,
                TITLE,
                &[
                    (Marker::Dot(BLUE), answer_legend),
                    (
                        Marker::Diamond(GOLD),
                        format!("mean per condition × question (n = {})", means.len()),
                    ),
                ],
            )?;
            let mut chart = axes.chart(root)?;
            chart.draw_series(drawn.iter().map(|&(i, x, y)| {
                let at = (x + JITTER * jitter(i, 0), y + JITTER * jitter(i, 1));
                Circle::new(at, 3, BLUE.mix(0.45).filled())
            }))?;
            chart.draw_series(means.iter().map(|&at| diamond(at, GOLD)))?;
            Ok(())
        },
    )
}

/// An answer as plotted: its index in the input (which sets its jitter),
/// its helpful environments and its score.
type Answer = (usize, f64, f64);

/// The plottable answers, each with its index in `points`, and those of
/// them drawn (at most [`MAX_DOTS_PER_VALUE`] per value, the first ones).
fn answers_of(points: &[(i64, i64)]) -> (Vec<Answer>, Vec<Answer>) {
    // Jittered by their index in the input, so one answer keeps its place
    // whatever else is plotted.
    let answers: Vec<Answer> = points
        .iter()
        .enumerate()
        .map(|(i, &(x, y))| (i, x as f64, y as f64))
        .filter(|&(_, x, y)| plottable(x) && plottable(y))
        .collect();
    let mut at_value: std::collections::BTreeMap<(i64, i64), usize> = Default::default();
    let drawn: Vec<Answer> = answers
        .iter()
        .copied()
        .filter(|&(i, _, _)| {
            let seen = at_value.entry(points[i]).or_default();
            *seen += 1;
            *seen <= MAX_DOTS_PER_VALUE
        })
        .collect();
    (answers, drawn)
}

/// The plot's chart: helpful environments along x, the score up y.
type HelpfulChart<'b> = ChartContext<'b, SVGBackend<'b>, Cartesian2d<Ticked, Ticked>>;

/// Both axes' whole-number ends: every answer and mean, and the score's
/// −5…5 whatever the data.
struct Axes {
    x_lo: f64,
    x_hi: f64,
    y_lo: f64,
    y_hi: f64,
}

impl Axes {
    fn fitting(answers: &[Answer], means: &[(f64, f64)]) -> Axes {
        let xs = answers.iter().map(|a| a.1).chain(means.iter().map(|m| m.0));
        let ys = answers.iter().map(|a| a.2).chain(means.iter().map(|m| m.1));
        let (x_lo, x_hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        let (y_lo, y_hi) = ys.fold((-5.0f64, 5.0f64), |(a, b), y| (a.min(y), b.max(y)));
        Axes {
            x_lo: x_lo.floor(),
            x_hi: x_hi.ceil(),
            y_lo: y_lo.floor(),
            y_hi: y_hi.ceil(),
        }
    }

    /// The chart under the legend with integer ticks, its mesh and the line
    /// at score 0 between "correct" above and "wrong" below.
    fn chart<'b>(
        &self,
        root: &Area<'b>,
    ) -> Result<HelpfulChart<'b>, DrawingAreaErrorKind<std::io::Error>> {
        let Axes {
            x_lo,
            x_hi,
            y_lo,
            y_hi,
        } = *self;
        let x_ticks = integer_ticks(x_lo as i64, x_hi as i64, 12);
        let y_ticks = integer_ticks(y_lo as i64, y_hi as i64, 12);
        let mut chart = below_legend(root).build_cartesian_2d(
            Ticked {
                range: x_lo - 0.7..x_hi + 0.7,
                ticks: x_ticks,
            },
            Ticked {
                range: y_lo - 0.7..y_hi + 0.7,
                ticks: y_ticks,
            },
        )?;
        let tick = |v: &f64| number(*v);
        house_mesh(&mut chart.configure_mesh())
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .x_desc("Helpful environments of the answer (count)")
            .y_desc("Confidence score of the answer (points)")
            .draw()?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(x_lo - 0.7, 0.0), (x_hi + 0.7, 0.0)],
            GREY.stroke_width(1),
        )))?;
        let (rx, ry) = chart.backend_coord(&(x_hi + 0.7, 0.0));
        root.draw(&Text::new(
            "correct \u{2191}",
            (rx - 6, ry - 4),
            anchored(font(12.0, MUTED), HPos::Right, VPos::Bottom),
        ))?;
        root.draw(&Text::new(
            "wrong \u{2193}",
            (rx - 6, ry + 4),
            anchored(font(12.0, MUTED), HPos::Right, VPos::Top),
        ))?;
        Ok(chart)
    }
}
