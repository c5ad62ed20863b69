//! The experimenter dashboard's plots (issue 9; paper Figs. 2–4) as SVG
//! strings: pure functions from plain data, drawn with `plotters`' SVG
//! backend, byte-identical for the same input (tests and caches compare).
//!
//! Text needs no font on the server. plotters is built without its `ttf` and
//! `ab_glyph` features, so it never opens a font file: the SVG backend writes
//! `<text>` elements that the viewer's browser sets in the pages' own font
//! stack (static/app.css). plotters then only *estimates* text extents
//! (0.7 em per byte), so the label areas and legends here are sized by hand
//! from the character count instead of relying on that estimate.
//!
//! The root is `<svg xmlns=… viewBox=…>` without a fixed `width`/`height`:
//! inlined in HTML it fills its container's width at its aspect ratio, and
//! with `xmlns` and no XML prolog the same string is both valid inline HTML
//! and a valid standalone file (serve it as [`CONTENT_TYPE`]). Each plot is
//! `role="img"` with an `aria-label`, a `<title>` and a `<desc>` that gives
//! the plotted numbers as text. Colours are those of the pages.
//!
//! Non-finite values are skipped (never drawn, never written as `NaN`); empty
//! input gives a "No data yet" panel with the plot's title.

use std::ops::Range;

use plotters::chart::MeshStyle;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::element::ComposedElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// The media type of a plot served as a download.
pub const CONTENT_TYPE: &str = "image/svg+xml";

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

/// One condition's count of training examples per strategy (Fig. 2), in the
/// order of the strategy labels passed to [`strategy_grid`].
#[derive(Debug, Clone, PartialEq)]
pub struct StrategyRow {
    pub label: String,
    pub counts: Vec<usize>,
}

// The pages' palette (static/app.css).
const INK: RGBColor = RGBColor(0x1d, 0x1d, 0x1d);
const PAPER: RGBColor = RGBColor(0xff, 0xff, 0xff);
const BLUE: RGBColor = RGBColor(0x2f, 0x6f, 0xde);
const BLUE_DARK: RGBColor = RGBColor(0x1d, 0x4f, 0xa8);
const GREY: RGBColor = RGBColor(0x9b, 0x9b, 0x9b);
const RULE: RGBColor = RGBColor(0xdd, 0xdd, 0xdd);
const BORDER: RGBColor = RGBColor(0xcc, 0xcc, 0xcc);
const NOTE: RGBColor = RGBColor(0xee, 0xf3, 0xfc);
/// Secondary text: grey dark enough to read (≥ 4.5:1 on white).
const MUTED: RGBColor = RGBColor(0x5f, 0x5f, 0x5f);
/// The autonomous car's yellow (#f5c400) darkened so that a line of it
/// stands out on white (≥ 3:1).
const GOLD: RGBColor = RGBColor(0xa8, 0x86, 0x00);
const FONT: &str = "system-ui, -apple-system, \"Segoe UI\", sans-serif";

/// Width of every plot's coordinate system (px); it scales with the page.
const WIDTH: u32 = 800;
/// Average advance of a character in the font stack (em), for layout.
const CHAR_EM: f64 = 0.56;

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type Drawn = Result<(), DrawingAreaErrorKind<std::io::Error>>;

/// Text of `px` pixels as written in the SVG (plotters divides by 1.24; the
/// sizes used are those for which that gives the exact integer back).
fn font(px: f64, color: RGBColor) -> TextStyle<'static> {
    FontDesc::new(FontFamily::Name(FONT), px * 1.24, FontStyle::Normal).color(&color)
}

fn bold(px: f64, color: RGBColor) -> TextStyle<'static> {
    FontDesc::new(FontFamily::Name(FONT), px * 1.24, FontStyle::Bold).color(&color)
}

fn anchored(style: TextStyle<'static>, h: HPos, v: VPos) -> TextStyle<'static> {
    style.pos(Pos::new(h, v))
}

/// Approximate width of `s` at `px` pixels.
fn text_width(s: &str, px: f64) -> f64 {
    s.chars().count() as f64 * px * CHAR_EM
}

/// A tick label: at most two decimals, trailing zeros dropped, a true minus.
fn number(v: f64) -> String {
    let r = (v * 100.0).round() / 100.0;
    let s = if (r - r.round()).abs() < 1e-9 {
        format!("{}", r.round() as i64)
    } else if ((r * 10.0).round() - r * 10.0).abs() < 1e-9 {
        format!("{r:.1}")
    } else {
        format!("{r:.2}")
    };
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().any(|c| c != '0' && c != '.') => format!("\u{2212}{rest}"),
        Some(rest) => rest.to_string(),
        None => s,
    }
}

/// Breaks `label` into lines of at most about `max_chars`, after a space,
/// `_` or `-` (kept at the line's end so the label reads as given).
fn wrap(label: &str, max_chars: usize) -> Vec<String> {
    let max_chars = max_chars.max(4);
    let mut pieces: Vec<String> = Vec::new();
    let mut current = String::new();
    for c in label.chars() {
        current.push(c);
        if matches!(c, ' ' | '_' | '-') {
            pieces.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        pieces.push(current);
    }
    let mut lines: Vec<String> = Vec::new();
    for piece in pieces {
        match lines.last_mut() {
            Some(line) if line.chars().count() + piece.trim_end().chars().count() <= max_chars => {
                line.push_str(&piece)
            }
            _ => lines.push(piece),
        }
    }
    lines
        .into_iter()
        .map(|l| l.trim_end_matches(' ').to_string())
        .collect()
}

fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// Draws with plotters into a string, then replaces the root's fixed size by
/// the accessible, scalable root described in the module's documentation.
fn render(height: u32, label: &str, desc: &str, draw: impl FnOnce(&Area) -> Drawn) -> String {
    let size = (WIDTH, height);
    let mut buf = String::new();
    let drawn = {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&PAPER)
            .and_then(|()| draw(&root))
            .and_then(|()| root.present())
    };
    // Plotters' SVG backend fails only on file I/O, which a string has not;
    // should that change, show the title rather than half a plot.
    let body = match drawn {
        Ok(()) => match buf.find(">\n") {
            Some(end) if buf.starts_with("<svg ") => buf[end + 2..].to_string(),
            _ => String::from("</svg>\n"),
        },
        Err(_) => String::from("</svg>\n"),
    };
    let label = escape(label);
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {w} {h}\" role=\"img\" \
         aria-label=\"{label}\" class=\"plot\" font-family=\"{font}\">\n\
         <title>{label}</title>\n<desc>{desc}</desc>\n{body}",
        w = size.0,
        h = size.1,
        font = escape(FONT),
        desc = escape(desc),
    )
}

/// The panel shown instead of a plot that has nothing to show yet.
fn no_data(title: &str, height: u32, what: &str) -> String {
    render(height, &format!("{title}: no data yet"), what, |root| {
        let (w, h) = (WIDTH as i32, height as i32);
        self::title(root, title)?;
        root.draw(&Rectangle::new([(24, 48), (w - 24, h - 24)], NOTE.filled()))?;
        root.draw(&Text::new(
            "No data yet",
            (w / 2, h / 2 + 6),
            anchored(bold(18.0, INK), HPos::Center, VPos::Bottom),
        ))?;
        root.draw(&Text::new(
            what.to_string(),
            (w / 2, h / 2 + 18),
            anchored(font(14.0, MUTED), HPos::Center, VPos::Top),
        ))
    })
}

/// The plot's title, centred at the top.
fn title(root: &Area, text: &str) -> Drawn {
    root.draw(&Text::new(
        text.to_string(),
        (WIDTH as i32 / 2, 22),
        anchored(bold(16.0, INK), HPos::Center, VPos::Center),
    ))
}

/// Space above a chart's plotting area for the title, and for a legend row.
const TOP: u32 = 44;
const TOP_WITH_LEGEND: u32 = 72;
const LEGEND_Y: i32 = 50;

/// An axis range over `lo..hi`, which holds zero: a margin on the sides
/// that have data (room for the value labels), none past a zero end, so
/// bars stand on the axis; never empty.
fn axis_with_zero(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    if span < 1e-9 {
        return (-1.0, 1.0);
    }
    let margin = span * 0.12;
    (
        if lo < 0.0 { lo - margin } else { 0.0 },
        if hi > 0.0 { hi + margin } else { 0.0 },
    )
}

/// Integer ticks from `lo` to `hi` (inclusive), at most about `max` of them,
/// a step of 1, 2 or 5 × 10^k apart (in i128: any two i64 are far apart
/// without overflow).
fn integer_ticks(lo: i64, hi: i64, max: i64) -> Vec<f64> {
    let (lo, hi, max) = (lo as i128, hi as i128, max as i128);
    let span = (hi - lo).max(1);
    let least = ((span + max - 1) / max).max(1);
    let mut power = 1i128;
    while power * 10 <= least {
        power *= 10;
    }
    let step = [1, 2, 5, 10]
        .into_iter()
        .map(|m| m * power)
        .find(|&s| s >= least)
        .unwrap_or(10 * power);
    let first = lo.div_euclid(step) * step;
    (0..=max + 1)
        .map(|k| first + k * step)
        .filter(|&t| lo <= t && t <= hi)
        .map(|t| t as f64)
        .collect()
}

/// Whether `v` can be placed on an axis: finite and of a size that an axis
/// of this dashboard can show (past 1e15 the pixel arithmetic loses meaning).
fn plottable(v: f64) -> bool {
    v.is_finite() && v.abs() < 1e15
}

/// A linear axis with the ticks given: integer ticks for counts and scores,
/// one tick per condition. (plotters' own `with_key_points` gives an f64 axis
/// that cannot be formatted.)
#[derive(Clone)]
struct Ticked {
    range: Range<f64>,
    ticks: Vec<f64>,
}

impl Ranged for Ticked {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let t = (value - self.range.start) / (self.range.end - self.range.start);
        limit.0 + ((limit.1 - limit.0) as f64 * t + 1e-3).floor() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.range.clone()
    }
}

/// A marker of a hand-drawn legend.
#[derive(Clone, Copy)]
enum Marker {
    Dot(RGBColor),
    Diamond(RGBColor),
    Line(RGBColor),
}

fn draw_marker(root: &Area, marker: Marker, (x, y): (i32, i32)) -> Drawn {
    match marker {
        Marker::Dot(c) => root.draw(&Circle::new((x, y), 4, c.mix(0.6).filled())),
        Marker::Diamond(c) => root.draw(&diamond((x, y), c)),
        Marker::Line(c) => root.draw(&PathElement::new(
            vec![(x - 10, y), (x + 10, y)],
            c.stroke_width(3),
        )),
    }
}

/// A diamond of 14 px around `at`, outlined in ink.
type Diamond<'a, C> =
    ComposedElement<C, SVGBackend<'a>, Polygon<(i32, i32)>, PathElement<(i32, i32)>>;

fn diamond<'a, C>(at: C, fill: RGBColor) -> Diamond<'a, C> {
    EmptyElement::at(at)
        + Polygon::new(vec![(0, -7), (7, 0), (0, 7), (-7, 0)], fill.filled())
        + PathElement::new(
            vec![(0, -7), (7, 0), (0, 7), (-7, 0), (0, -7)],
            INK.stroke_width(1),
        )
}

/// A row of legend entries starting at `(x, y)`.
/// The mesh every plot shares: bold rules only, grey axes, 14 px ink labels.
fn house_mesh<'m, 'a, 'b, X: Ranged, Y: Ranged>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, SVGBackend<'a>>,
) -> &'m mut MeshStyle<'a, 'b, X, Y, SVGBackend<'a>> {
    mesh.max_light_lines(0)
        .bold_line_style(RULE)
        .axis_style(GREY)
        .label_style(font(14.0, INK))
        .axis_desc_style(font(14.0, INK))
}

/// The chart builder of a plot with a legend above it (the margins and
/// label areas the legend's plots share).
fn below_legend<'a, 'b>(root: &'a Area<'b>) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
    let mut builder = ChartBuilder::on(root);
    builder
        .margin_top(TOP_WITH_LEGEND)
        .margin_left(16)
        .margin_right(24)
        .margin_bottom(8)
        .x_label_area_size(56)
        .y_label_area_size(72);
    builder
}

fn legend(root: &Area, (x, y): (i32, i32), items: &[(Marker, String)]) -> Drawn {
    let mut x = x;
    for (marker, text) in items {
        draw_marker(root, *marker, (x + 10, y))?;
        root.draw(&Text::new(
            text.clone(),
            (x + 26, y),
            anchored(font(12.0, INK), HPos::Left, VPos::Center),
        ))?;
        x += 26 + text_width(text, 12.0) as i32 + 28;
    }
    Ok(())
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

/// Fig. 2: for each condition (row) the number of training examples of each
/// strategy (column), as squares shaded from white (0) to dark blue (4 or
/// the largest count, whichever is more) with the count written in them.
/// Counts past the last strategy are ignored; a missing count shows "–".
pub fn strategy_grid(rows: &[StrategyRow], strategies: &[&str]) -> String {
    const TITLE: &str = "Training examples per strategy";
    if rows.is_empty() || strategies.is_empty() {
        return no_data(
            TITLE,
            300,
            "The number of training examples per strategy for each condition appears once the plan is known.",
        );
    }
    let cols = strategies.len();
    let max_count = rows
        .iter()
        .flat_map(|r| r.counts.iter().take(cols))
        .copied()
        .max()
        .unwrap_or(0);
    let scale = max_count.max(4);
    let row_label_w = rows
        .iter()
        .map(|r| text_width(&r.label, 14.0))
        .fold(0.0, f64::max)
        .clamp(60.0, 240.0) as i32;
    let left = 16 + row_label_w + 12;
    let cell_w = ((WIDTH as i32 - left - 24) / cols as i32).clamp(24, 80);
    let cell_h = 40;
    let max_chars = ((cell_w - 4) as f64 / (12.0 * CHAR_EM)).floor() as usize;
    let headers: Vec<Vec<String>> = strategies.iter().map(|s| wrap(s, max_chars)).collect();
    let header_lines = headers.iter().map(Vec::len).max().unwrap_or(1) as i32;
    let grid_top = 48 + 20 + header_lines * 15 + 8;
    let grid_bottom = grid_top + rows.len() as i32 * cell_h;
    let height = (grid_bottom + 64) as u32;
    let desc = rows
        .iter()
        .map(|r| {
            let cells = strategies
                .iter()
                .enumerate()
                .map(|(j, s)| match r.counts.get(j) {
                    Some(c) => format!("{s} {c}"),
                    None => format!("{s} missing"),
                })
                .collect::<Vec<_>>()
                .join(", ");
            format!("{}: {cells}.", r.label)
        })
        .collect::<Vec<_>>()
        .join(" ");
    let shade = |count: usize| {
        let t = count as f64 / scale as f64;
        let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
        (
            RGBColor(
                mix(0xff, BLUE_DARK.0),
                mix(0xff, BLUE_DARK.1),
                mix(0xff, BLUE_DARK.2),
            ),
            if t > 0.45 { PAPER } else { INK },
        )
    };

    render(
        height,
        &format!("{TITLE}: number of training examples of each strategy, per condition"),
        &desc,
        |root| {
            let grid_w = cell_w * cols as i32;
            title(root, TITLE)?;
            root.draw(&Text::new(
                "Strategy of the example",
                (left + grid_w / 2, 52),
                anchored(font(14.0, INK), HPos::Center, VPos::Center),
            ))?;
            root.draw(&Text::new(
                "Condition",
                (left - 12, grid_top - 8),
                anchored(font(14.0, INK), HPos::Right, VPos::Bottom),
            ))?;
            for (j, lines) in headers.iter().enumerate() {
                let cx = left + cell_w * j as i32 + cell_w / 2;
                let first = grid_top - 8 - 15 * (lines.len() as i32 - 1);
                for (l, line) in lines.iter().enumerate() {
                    root.draw(&Text::new(
                        line.clone(),
                        (cx, first + 15 * l as i32),
                        anchored(font(12.0, INK), HPos::Center, VPos::Bottom),
                    ))?;
                }
            }
            for (i, row) in rows.iter().enumerate() {
                let y = grid_top + cell_h * i as i32;
                root.draw(&Text::new(
                    row.label.clone(),
                    (left - 12, y + cell_h / 2),
                    anchored(font(14.0, INK), HPos::Right, VPos::Center),
                ))?;
                for j in 0..cols {
                    let x = left + cell_w * j as i32;
                    let (x0, y0, x1, y1) = (x + 2, y + 2, x + cell_w - 2, y + cell_h - 2);
                    let (fill, text_colour, text) = match row.counts.get(j) {
                        Some(&c) => {
                            let (fill, ink) = shade(c);
                            (fill, if c == 0 { GREY } else { ink }, c.to_string())
                        }
                        None => (PAPER, GREY, "\u{2013}".to_string()),
                    };
                    root.draw(&Rectangle::new([(x0, y0), (x1, y1)], fill.filled()))?;
                    root.draw(&Rectangle::new(
                        [(x0, y0), (x1, y1)],
                        BORDER.stroke_width(1),
                    ))?;
                    root.draw(&Text::new(
                        text,
                        (x + cell_w / 2, y + cell_h / 2),
                        anchored(font(14.0, text_colour), HPos::Center, VPos::Center),
                    ))?;
                }
            }
            // The scale: a few swatches from 0 to the darkest.
            let ly = grid_bottom + 30;
            let caption = "Examples per cell (count):";
            root.draw(&Text::new(
                caption,
                (left, ly),
                anchored(font(12.0, MUTED), HPos::Left, VPos::Center),
            ))?;
            let mut x = left + text_width(caption, 12.0) as i32 + 12;
            let steps: Vec<usize> = if scale <= 8 {
                (0..=scale).collect()
            } else {
                (0..=4).map(|k| k * scale / 4).collect()
            };
            for c in steps {
                let (fill, ink) = shade(c);
                root.draw(&Rectangle::new(
                    [(x, ly - 11), (x + 26, ly + 11)],
                    fill.filled(),
                ))?;
                root.draw(&Rectangle::new(
                    [(x, ly - 11), (x + 26, ly + 11)],
                    BORDER.stroke_width(1),
                ))?;
                root.draw(&Text::new(
                    c.to_string(),
                    (x + 13, ly),
                    anchored(
                        font(12.0, if c == 0 { GREY } else { ink }),
                        HPos::Center,
                        VPos::Center,
                    ),
                ))?;
                x += 30;
            }
            Ok(())
        },
    )
}

/// A deterministic offset in [-1, 1) from `index` and `salt` (SplitMix64),
/// so that the same data always jitters the same way.
fn jitter(index: usize, salt: u64) -> f64 {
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
const JITTER: f64 = 0.3;

/// Dots drawn at one (helpful, score) value at most: past this many the
/// jittered cloud is solid anyway, and 10,000 participants' 60,000 answers
/// would otherwise make a 6 MB page.
const MAX_DOTS_PER_VALUE: usize = 40;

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
    // Jittered by their index in the input, so one answer keeps its place
    // whatever else is plotted.
    let answers: Vec<(usize, f64, f64)> = points
        .iter()
        .enumerate()
        .map(|(i, &(x, y))| (i, x as f64, y as f64))
        .filter(|&(_, x, y)| plottable(x) && plottable(y))
        .collect();
    let mut at_value: std::collections::BTreeMap<(i64, i64), usize> = Default::default();
    let drawn: Vec<(usize, f64, f64)> = answers
        .iter()
        .copied()
        .filter(|&(i, _, _)| {
            let seen = at_value.entry(points[i]).or_default();
            *seen += 1;
            *seen <= MAX_DOTS_PER_VALUE
        })
        .collect();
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
    let xs = answers.iter().map(|a| a.1).chain(means.iter().map(|m| m.0));
    let ys = answers.iter().map(|a| a.2).chain(means.iter().map(|m| m.1));
    let (x_lo, x_hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let (y_lo, y_hi) = ys.fold((-5.0f64, 5.0f64), |(a, b), y| (a.min(y), b.max(y)));
    let (x_lo, x_hi) = (x_lo.floor(), x_hi.ceil());
    let (y_lo, y_hi) = (y_lo.floor(), y_hi.ceil());
    let x_ticks = integer_ticks(x_lo as i64, x_hi as i64, 12);
    let y_ticks = integer_ticks(y_lo as i64, y_hi as i64, 12);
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
            title(root, TITLE)?;
            legend(
                root,
                (88, LEGEND_Y),
                &[
                    (Marker::Dot(BLUE), answer_legend),
                    (
                        Marker::Diamond(GOLD),
                        format!("mean per condition × question (n = {})", means.len()),
                    ),
                ],
            )?;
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
            chart.draw_series(drawn.iter().map(|&(i, x, y)| {
                let at = (x + JITTER * jitter(i, 0), y + JITTER * jitter(i, 1));
                Circle::new(at, 3, BLUE.mix(0.45).filled())
            }))?;
            chart.draw_series(means.iter().map(|&at| diamond(at, GOLD)))?;
            Ok(())
        },
    )
}

/// The unit of the time axis: the largest of minutes, hours and days that
/// still gives a few ticks over `span_ms`.
fn time_unit(span_ms: i128) -> (f64, &'static str) {
    const MINUTE: i128 = 60_000;
    if span_ms <= 2 * 60 * MINUTE {
        (MINUTE as f64, "minutes")
    } else if span_ms <= 72 * 60 * MINUTE {
        ((60 * MINUTE) as f64, "hours")
    } else {
        ((24 * 60 * MINUTE) as f64, "days")
    }
}

/// `ms` since the Unix epoch as "YYYY-MM-DD HH:MM" (UTC).
fn utc(ms: i64) -> String {
    match time::OffsetDateTime::from_unix_timestamp_nanos(ms as i128 * 1_000_000) {
        Ok(t) => format!(
            "{:04}-{:02}-{:02} {:02}:{:02}",
            t.year(),
            u8::from(t.month()),
            t.day(),
            t.hour(),
            t.minute()
        ),
        Err(_) => format!("{ms} ms after the epoch"),
    }
}

/// Points of the cumulative count of `times` as a step line, `x` in `unit`
/// since `origin`, ending at `x_end`. Events closer than a 2000th of the
/// span are merged into one step (under half a pixel), so the path stays
/// small however many participants there are.
fn steps(times: &[i64], origin: i64, span_ms: i128, unit: f64, x_end: f64) -> Vec<(f64, f64)> {
    let mut sorted = times.to_vec();
    sorted.sort_unstable();
    let at = |t: i64| (t as i128 - origin as i128) as f64 / unit;
    let bucket = |t: i64| (t as i128 - origin as i128) * 2000 / span_ms.max(1);
    let mut out = vec![(0.0, 0.0)];
    let mut count = 0usize;
    let mut i = 0;
    while i < sorted.len() {
        let b = bucket(sorted[i]);
        let x = at(sorted[i]);
        let mut j = i;
        while j < sorted.len() && bucket(sorted[j]) == b {
            j += 1;
        }
        out.push((x, count as f64));
        count += j - i;
        out.push((x, count as f64));
        i = j;
    }
    out.push((x_end, count as f64));
    out
}

/// Cumulative arrivals and completions (count) against time since the first
/// arrival, in minutes, hours or days as the span requires; the first
/// arrival's UTC time is in the axis label.
pub fn arrivals_over_time(arrivals_ms: &[i64], completions_ms: &[i64]) -> String {
    const TITLE: &str = "Arrivals and completions over time";
    let all = arrivals_ms.iter().chain(completions_ms).copied();
    let (Some(origin), Some(last)) = (all.clone().min(), all.max()) else {
        return no_data(
            TITLE,
            300,
            "Cumulative arrivals and completions (participants) appear here once the first participant arrives.",
        );
    };
    let span = last as i128 - origin as i128;
    let (unit, unit_name) = time_unit(span);
    let x_end = (span as f64 / unit).max(1.0);
    let arrivals = steps(arrivals_ms, origin, span, unit, x_end);
    let completions = steps(completions_ms, origin, span, unit, x_end);
    let top = arrivals_ms.len().max(completions_ms.len()).max(1) as f64;
    let desc = format!(
        "{} arrivals and {} completions between {} UTC and {} UTC.",
        arrivals_ms.len(),
        completions_ms.len(),
        utc(origin),
        utc(last)
    );

    render(
        440,
        &format!("{TITLE}: cumulative number of participants who arrived and who completed"),
        &desc,
        |root| {
            title(root, TITLE)?;
            legend(
                root,
                (88, LEGEND_Y),
                &[
                    (
                        Marker::Line(BLUE),
                        format!("arrived (n = {})", arrivals_ms.len()),
                    ),
                    (
                        Marker::Line(GOLD),
                        format!("completed (n = {})", completions_ms.len()),
                    ),
                ],
            )?;
            let mut chart = below_legend(root).build_cartesian_2d(0.0..x_end, 0.0..top * 1.08)?;
            let tick = |v: &f64| number(*v);
            let count_tick = |v: &f64| {
                if (v - v.round()).abs() < 1e-9 {
                    number(*v)
                } else {
                    String::new()
                }
            };
            house_mesh(&mut chart.configure_mesh())
                .x_label_formatter(&tick)
                .y_label_formatter(&count_tick)
                .x_desc(format!(
                    "Time since the first arrival, {} UTC ({unit_name})",
                    utc(origin)
                ))
                .y_desc("Participants (cumulative count)")
                .draw()?;
            chart.draw_series(LineSeries::new(arrivals, BLUE.stroke_width(2)))?;
            chart.draw_series(LineSeries::new(completions, GOLD.stroke_width(3)))?;
            Ok(())
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cp(label: &str, mean: f64, ci: Option<(f64, f64)>, n: usize) -> ConditionPoint {
        ConditionPoint {
            label: label.to_string(),
            mean,
            ci,
            n,
        }
    }

    const STRATEGIES: [&str; 8] = [
        "merge_ahead",
        "merge_behind",
        "brake_follow",
        "brake_pass",
        "tailgate_speed_up",
        "tailgate_yield",
        "other_merge",
        "other_forward",
    ];

    fn conditions() -> Vec<ConditionPoint> {
        vec![
            cp("det-euclid", 14.3, Some((10.9, 17.7)), 25),
            cp("coverage-random", 8.9, Some((5.0, 12.8)), 29),
            cp("exact", -2.5, Some((-7.5, 2.5)), 24),
            cp("random", 6.0, None, 1),
            cp("prob-reward", 8.0, Some((3.9, 12.1)), 24),
            cp("prob-euclid", 12.2, Some((8.0, 16.4)), 22),
            cp("strategy", 11.0, Some((7.0, 15.0)), 23),
        ]
    }

    fn rows() -> Vec<StrategyRow> {
        vec![
            StrategyRow {
                label: "exact".to_string(),
                counts: vec![4, 0, 0, 0, 0, 0, 1, 1],
            },
            StrategyRow {
                label: "det-euclid".to_string(),
                counts: vec![1, 1, 1, 1, 1, 1, 0, 0],
            },
        ]
    }

    const T0: i64 = 1_797_340_000_000;

    /// Every plot with data, and every plot with none.
    fn all_plots() -> Vec<(&'static str, String)> {
        let answers: Vec<(i64, i64)> = (0..60).map(|i| (i % 7 - 2, i % 11 - 5)).collect();
        vec![
            ("confidence", confidence_by_condition(&conditions())),
            ("strategy", strategy_grid(&rows(), &STRATEGIES)),
            (
                "helpful",
                helpful_vs_score(&answers, &[(1.5, 2.0), (-0.5, -1.25)]),
            ),
            (
                "arrivals",
                arrivals_over_time(&[T0, T0 + 60_000, T0 + 600_000], &[T0 + 900_000]),
            ),
            ("confidence empty", confidence_by_condition(&[])),
            ("strategy empty", strategy_grid(&[], &STRATEGIES)),
            ("strategy no columns", strategy_grid(&rows(), &[])),
            ("helpful empty", helpful_vs_score(&[], &[])),
            ("arrivals empty", arrivals_over_time(&[], &[])),
        ]
    }

    /// Parses `svg` and checks what every plot must be: one `<svg>` root
    /// usable inline and standalone, scalable, accessible, with no
    /// non-finite number written anywhere.
    fn check_plot(name: &str, svg: &str) -> Vec<String> {
        assert!(
            svg.starts_with("<svg "),
            "{name}: no XML prolog, <svg first"
        );
        assert!(!svg.contains("<?xml"), "{name}");
        assert!(!svg.contains("NaN"), "{name}: NaN in the output");
        let doc = roxmltree::Document::parse(svg)
            .unwrap_or_else(|e| panic!("{name}: not well-formed XML: {e}"));
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "svg", "{name}");
        assert_eq!(
            root.tag_name().namespace(),
            Some("http://www.w3.org/2000/svg"),
            "{name}"
        );
        let view_box: Vec<f64> = root
            .attribute("viewBox")
            .unwrap_or_else(|| panic!("{name}: no viewBox"))
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(view_box.len(), 4, "{name}");
        assert!(view_box[2] > 0.0 && view_box[3] > 0.0, "{name}");
        assert_eq!(root.attribute("width"), None, "{name}: fixed width");
        assert_eq!(root.attribute("height"), None, "{name}: fixed height");
        assert_eq!(root.attribute("role"), Some("img"), "{name}");
        let label = root.attribute("aria-label").unwrap_or_default();
        assert!(!label.is_empty(), "{name}: no aria-label");
        let first = root.first_element_child().unwrap();
        assert_eq!(first.tag_name().name(), "title", "{name}");
        assert_eq!(first.text(), Some(label), "{name}");
        // Every number written is finite and of a sensible size.
        for node in doc.descendants().filter(|n| n.is_element()) {
            for attr in node.attributes() {
                assert!(!attr.value().contains("inf"), "{name}: {attr:?}");
            }
            for attr in ["x", "y", "cx", "cy", "x1", "x2", "y1", "y2"] {
                if let Some(v) = node.attribute(attr) {
                    let v: f64 = v.parse().unwrap();
                    assert!(v.is_finite() && v.abs() < 1e5, "{name}: {attr}={v}");
                }
            }
            if let Some(size) = node.attribute("font-size") {
                assert!(size.parse::<u32>().is_ok(), "{name}: font-size {size}");
            }
        }
        doc.descendants()
            .filter(|n| n.has_tag_name("text"))
            .map(|n| n.text().unwrap_or_default().trim().to_string())
            .collect()
    }

    /// Whether some run of consecutive text lines reads `label` (long
    /// labels are wrapped over lines).
    fn shows(texts: &[String], label: &str) -> bool {
        (0..texts.len()).any(|i| {
            let mut joined = String::new();
            texts[i..].iter().any(|t| {
                joined.push_str(t);
                joined == label
            })
        })
    }

    #[test]
    fn every_plot_is_one_well_formed_scalable_accessible_svg() {
        for (name, svg) in all_plots() {
            let texts = check_plot(name, &svg);
            assert!(!texts.is_empty(), "{name}: no text");
        }
    }

    #[test]
    fn empty_input_gives_a_no_data_panel_with_the_title() {
        for (name, svg) in all_plots() {
            let texts = check_plot(name, &svg);
            let empty = name.contains("empty") || name.contains("no columns");
            assert_eq!(
                texts.iter().any(|t| t == "No data yet"),
                empty,
                "{name}: {texts:?}"
            );
            let title = match name.split(' ').next() {
                Some("confidence") => "Confidence score by condition",
                Some("strategy") => "Training examples per strategy",
                Some("helpful") => "Helpful environments and confidence score",
                _ => "Arrivals and completions over time",
            };
            assert_eq!(texts.first().map(String::as_str), Some(title), "{name}");
        }
        let none = confidence_by_condition(&[cp("a", f64::NAN, None, 0)]);
        assert!(check_plot("only NaN", &none).contains(&"No data yet".to_string()));
    }

    #[test]
    fn same_input_gives_identical_output() {
        for ((name, a), (_, b)) in all_plots().into_iter().zip(all_plots()) {
            assert!(a == b, "{name} differs between two renders");
        }
    }

    #[test]
    fn confidence_plot_shows_every_label_its_n_and_its_mean() {
        let svg = confidence_by_condition(&conditions());
        let texts = check_plot("confidence", &svg);
        for p in conditions() {
            assert!(shows(&texts, &p.label), "{} missing in {texts:?}", p.label);
            assert!(texts.contains(&format!("n = {}", p.n)), "n of {}", p.label);
        }
        // A long label is wrapped, not cut.
        assert!(texts.contains(&"coverage-".to_string()), "{texts:?}");
        assert!(texts.contains(&"14.3".to_string()));
        assert!(texts.contains(&"\u{2212}2.5".to_string()), "{texts:?}");
        for t in [
            "Confidence score by condition",
            "Mean confidence score (points)",
            "Condition",
        ] {
            assert!(texts.contains(&t.to_string()), "{t}");
        }
        assert!(svg.contains("coverage-random: mean 8.9 points, 95 % CI 5 to 12.8, n = 29."));
    }

    #[test]
    fn confidence_axis_fits_the_data_and_includes_zero() {
        let ticks = |points: &[ConditionPoint]| {
            check_plot("axis", &confidence_by_condition(points))
                .into_iter()
                .filter_map(|t| t.replace('\u{2212}', "-").parse::<f64>().ok())
                .collect::<Vec<f64>>()
        };
        // Far from zero, small scale: zero is still on the axis.
        let high = ticks(&[cp("a", 20.0, Some((19.0, 21.0)), 5)]);
        assert!(high.contains(&0.0), "{high:?}");
        assert!(high.iter().all(|&t| (0.0..=25.0).contains(&t)), "{high:?}");
        // The axis follows the data, not the −30…30 of a total.
        let low = ticks(&[cp("a", -2.0, Some((-3.0, -1.0)), 5)]);
        assert!(low.contains(&0.0) && low.contains(&-3.0), "{low:?}");
        assert!(low.iter().all(|&t| (-4.0..=0.0).contains(&t)), "{low:?}");
    }

    #[test]
    fn a_mean_without_interval_is_drawn_and_marked() {
        let svg = confidence_by_condition(&[
            cp("one", 3.0, None, 1),
            cp("open", 2.0, Some((f64::NEG_INFINITY, 4.0)), 9),
            cp("both", 1.0, Some((0.0, 2.0)), 9),
        ]);
        let texts = check_plot("no ci", &svg);
        assert!(texts.contains(&"3.0 (CI n/a)".to_string()), "{texts:?}");
        assert!(texts.contains(&"2.0 (CI n/a)".to_string()), "{texts:?}");
        assert!(texts.contains(&"1.0".to_string()), "{texts:?}");
        // Two grey bars and one blue, each still drawn.
        assert_eq!(svg.matches("fill=\"#9B9B9B\"").count(), 2);
        assert_eq!(svg.matches("fill=\"#2F6FDE\"").count(), 1);
        assert!(svg.contains("one: mean 3 points, CI not computable, n = 1."));
    }

    #[test]
    fn non_finite_values_are_skipped_and_never_written() {
        let svg = confidence_by_condition(&[
            cp("fine", 4.0, Some((2.0, 6.0)), 10),
            cp("nan", f64::NAN, Some((f64::NAN, 1.0)), 3),
            cp("huge", 1e300, None, 3),
        ]);
        let texts = check_plot("nan confidence", &svg);
        assert!(texts.contains(&"no mean".to_string()));
        assert_eq!(texts.iter().filter(|t| *t == "no mean").count(), 2);
        assert!(shows(&texts, "nan") && shows(&texts, "huge"));
        let svg = helpful_vs_score(
            &[(1, 2)],
            &[(f64::NAN, 1.0), (2.0, f64::INFINITY), (1.0, 1.0)],
        );
        check_plot("nan helpful", &svg);
        assert_eq!(
            svg.matches("<polygon").count(),
            1 + 1,
            "one cell mean + legend"
        );
        let extreme = helpful_vs_score(&[(i64::MIN, 0), (i64::MAX, 5), (0, 1)], &[]);
        check_plot("extreme helpful", &extreme);
        let extreme = arrivals_over_time(&[i64::MIN, 0, i64::MAX], &[i64::MAX]);
        check_plot("extreme arrivals", &extreme);
    }

    #[test]
    fn labels_are_escaped() {
        let svg = confidence_by_condition(&[cp("<b>&\"x\"", 1.0, None, 1)]);
        let texts = check_plot("escaped", &svg);
        assert!(shows(&texts, "<b>&\"x\""), "{texts:?}");
        assert!(!svg.contains("<b>"));
    }

    #[test]
    fn strategy_grid_shows_every_label_and_count() {
        let svg = strategy_grid(&rows(), &STRATEGIES);
        let texts = check_plot("strategy", &svg);
        for s in STRATEGIES {
            assert!(shows(&texts, s), "{s} missing in {texts:?}");
        }
        for r in rows() {
            assert!(texts.contains(&r.label), "{}", r.label);
        }
        assert!(svg.contains("exact: merge_ahead 4, merge_behind 0,"));
        // 16 cells + the scale's 5 swatches: 0 ×(7 + 1), 1 ×(8 + 1), 4 ×(1 + 1).
        let count = |s: &str| texts.iter().filter(|t| *t == s).count();
        assert_eq!((count("0"), count("1"), count("4")), (8, 9, 2), "{texts:?}");
        // The darkest cell is the largest count.
        assert!(svg.contains("fill=\"#1D4FA8\""));
    }

    #[test]
    fn strategy_grid_marks_missing_counts_and_ignores_extra_ones() {
        let rows = [
            StrategyRow {
                label: "short".to_string(),
                counts: vec![2],
            },
            StrategyRow {
                label: "long".to_string(),
                counts: vec![1, 0, 9],
            },
        ];
        let svg = strategy_grid(&rows, &["a", "b"]);
        let texts = check_plot("mismatch", &svg);
        assert_eq!(texts.iter().filter(|t| *t == "\u{2013}").count(), 1);
        assert!(!texts.contains(&"9".to_string()), "{texts:?}");
        assert!(svg.contains("short: a 2, b missing."));
    }

    #[test]
    fn jitter_separates_identical_points_and_stays_near_them() {
        let svg = helpful_vs_score(&[(1, 2); 20], &[]);
        check_plot("jitter", &svg);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let centres: Vec<(String, String)> = doc
            .descendants()
            .filter(|n| n.has_tag_name("circle") && n.attribute("r") == Some("3"))
            .map(|n| {
                (
                    n.attribute("cx").unwrap().to_string(),
                    n.attribute("cy").unwrap().to_string(),
                )
            })
            .collect();
        assert_eq!(centres.len(), 20);
        let mut distinct = centres.clone();
        distinct.sort();
        distinct.dedup();
        assert!(distinct.len() >= 18, "{centres:?}");
        let offsets: Vec<f64> = (0..10_000).map(|i| jitter(i, 0)).collect();
        assert!(offsets.iter().all(|o| (-1.0..1.0).contains(o)));
        let mean = offsets.iter().sum::<f64>() / offsets.len() as f64;
        assert!(mean.abs() < 0.05, "centred: {mean}");
        assert!(offsets.iter().any(|&o| o < -0.9) && offsets.iter().any(|&o| o > 0.9));
        assert_ne!(jitter(3, 0), jitter(3, 1), "x and y jitter differ");
    }

    #[test]
    fn many_answers_at_one_value_are_capped_but_counted() {
        let mut answers = vec![(1, 2); MAX_DOTS_PER_VALUE + 50];
        answers.push((0, -1));
        let svg = helpful_vs_score(&answers, &[]);
        let texts = check_plot("capped", &svg);
        assert_eq!(
            svg.matches("<circle").count(),
            MAX_DOTS_PER_VALUE + 1 + 1,
            "capped value + the other + legend"
        );
        let legend = format!(
            "answer (n = {}, jittered, \u{2264} {MAX_DOTS_PER_VALUE} shown per value)",
            MAX_DOTS_PER_VALUE + 51
        );
        assert!(texts.contains(&legend), "{texts:?}");
    }

    #[test]
    fn helpful_plot_has_both_markers_and_its_axes() {
        let svg = helpful_vs_score(&[(0, 3), (2, -4), (2, -4)], &[(1.0, 0.5)]);
        let texts = check_plot("helpful", &svg);
        assert_eq!(svg.matches("<circle").count(), 3 + 1, "answers + legend");
        assert_eq!(svg.matches("<polygon").count(), 1 + 1, "mean + legend");
        for t in [
            "Helpful environments of the answer (count)",
            "Confidence score of the answer (points)",
            "answer (n = 3, jittered)",
            "mean per condition × question (n = 1)",
        ] {
            assert!(texts.contains(&t.to_string()), "{t} in {texts:?}");
        }
        // The score axis is −5…5 whatever the data.
        assert!(texts.contains(&"5".to_string()) && texts.contains(&"\u{2212}5".to_string()));
    }

    #[test]
    fn arrivals_axis_unit_follows_the_span() {
        let axis = |span_ms: i64| {
            check_plot("unit", &arrivals_over_time(&[T0, T0 + span_ms], &[]))
                .into_iter()
                .find(|t| t.starts_with("Time since"))
                .unwrap()
        };
        assert!(axis(30 * 60_000).ends_with("(minutes)"));
        assert!(axis(5 * 3_600_000).ends_with("(hours)"));
        assert!(axis(5 * 86_400_000).ends_with("(days)"));
        assert!(axis(0).ends_with("(minutes)"));
        assert_eq!(
            axis(1000),
            "Time since the first arrival, 2026-12-15 13:06 UTC (minutes)"
        );
        assert_eq!(utc(0), "1970-01-01 00:00");
        assert_eq!(utc(-60_000), "1969-12-31 23:59");
    }

    #[test]
    fn arrivals_plot_counts_both_lines() {
        let svg = arrivals_over_time(&[T0 + 5, T0, T0 + 9], &[T0 + 50]);
        let texts = check_plot("arrivals", &svg);
        assert!(texts.contains(&"arrived (n = 3)".to_string()), "{texts:?}");
        assert!(texts.contains(&"completed (n = 1)".to_string()));
        assert!(texts.contains(&"Participants (cumulative count)".to_string()));
        // Each line: from the origin, a rise per event, on to the end.
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let lines: Vec<usize> = doc
            .descendants()
            .filter(|n| n.has_tag_name("polyline"))
            .filter_map(|n| n.attribute("points"))
            .map(|p| p.split_whitespace().count())
            .filter(|&n| n > 2)
            .collect();
        assert_eq!(lines, [1 + 2 * 3 + 1, 1 + 2 + 1], "arrivals, completions");
    }

    #[test]
    fn cumulative_steps_rise_to_the_total_and_stay_small() {
        let times: Vec<i64> = (0..10_000)
            .rev()
            .map(|i| T0 + i * 7_919 % 86_400_000)
            .collect();
        let span = 86_400_000i128;
        let line = steps(&times, T0, span, 3_600_000.0, 24.0);
        assert_eq!(line.last(), Some(&(24.0, 10_000.0)));
        assert!(
            line.windows(2)
                .all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1)
        );
        assert!(line.len() <= 2 * 2001 + 2, "{}", line.len());
        // Few events: one step each, at its time.
        let line = steps(&[T0 + 60_000, T0], T0, 60_000, 60_000.0, 1.0);
        assert_eq!(
            line,
            vec![
                (0.0, 0.0),
                (0.0, 0.0),
                (0.0, 1.0),
                (1.0, 1.0),
                (1.0, 2.0),
                (1.0, 2.0)
            ]
        );
    }

    #[test]
    fn wrapped_lines_read_as_the_label() {
        assert_eq!(wrap("coverage-random", 10), ["coverage-", "random"]);
        assert_eq!(wrap("tailgate_speed_up", 10), ["tailgate_", "speed_up"]);
        assert_eq!(wrap("noise*", 10), ["noise*"]);
        for label in ["a b c d e f", "det-euclid", "x__y", "", "—long—label—"] {
            let lines = wrap(label, 4);
            assert_eq!(lines.concat().replace(' ', ""), label.replace(' ', ""));
        }
    }

    #[test]
    fn tick_numbers_are_short_with_a_true_minus() {
        assert_eq!(number(0.0), "0");
        assert_eq!(number(-0.0001), "0");
        assert_eq!(number(-2.5), "\u{2212}2.5");
        assert_eq!(number(10.0), "10");
        assert_eq!(number(0.125), "0.13");
        assert_eq!(
            integer_ticks(-3, 9, 12),
            (-3..=9).map(f64::from).collect::<Vec<_>>()
        );
        assert_eq!(
            integer_ticks(0, 100, 12),
            (0..=100).step_by(10).map(f64::from).collect::<Vec<_>>()
        );
        assert!(integer_ticks(i64::MIN, i64::MAX, 12).len() <= 14);
    }
}
