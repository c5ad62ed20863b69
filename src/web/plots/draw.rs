//! What every plot shares: the palette and fonts, text sizing and
//! escaping, the SVG root with its accessible title and description, the
//! "No data yet" panel, axes and ticks, markers and the legend.

use std::ops::Range;

use plotters::chart::MeshStyle;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::element::ComposedElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

// The pages' palette (static/app.css).
pub(super) const INK: RGBColor = RGBColor(0x1d, 0x1d, 0x1d);
pub(super) const PAPER: RGBColor = RGBColor(0xff, 0xff, 0xff);
pub(super) const BLUE: RGBColor = RGBColor(0x2f, 0x6f, 0xde);
pub(super) const BLUE_DARK: RGBColor = RGBColor(0x1d, 0x4f, 0xa8);
pub(super) const GREY: RGBColor = RGBColor(0x9b, 0x9b, 0x9b);
pub(super) const RULE: RGBColor = RGBColor(0xdd, 0xdd, 0xdd);
pub(super) const BORDER: RGBColor = RGBColor(0xcc, 0xcc, 0xcc);
pub(super) const NOTE: RGBColor = RGBColor(0xee, 0xf3, 0xfc);
/// Secondary text: grey dark enough to read (≥ 4.5:1 on white).
pub(super) const MUTED: RGBColor = RGBColor(0x5f, 0x5f, 0x5f);
/// The autonomous car's yellow (#f5c400) darkened so that a line of it
/// stands out on white (≥ 3:1).
pub(super) const GOLD: RGBColor = RGBColor(0xa8, 0x86, 0x00);
pub(super) const FONT: &str = "system-ui, -apple-system, \"Segoe UI\", sans-serif";

/// Width of every plot's coordinate system (px); it scales with the page.
pub(super) const WIDTH: u32 = 800;
/// Average advance of a character in the font stack (em), for layout.
pub(super) const CHAR_EM: f64 = 0.56;

pub(super) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
pub(super) type Drawn = Result<(), DrawingAreaErrorKind<std::io::Error>>;

/// Text of `px` pixels as written in the SVG (plotters divides by 1.24; the
/// sizes used are those for which that gives the exact integer back).
pub(super) fn font(px: f64, color: RGBColor) -> TextStyle<'static> {
    FontDesc::new(FontFamily::Name(FONT), px * 1.24, FontStyle::Normal).color(&color)
}

pub(super) fn bold(px: f64, color: RGBColor) -> TextStyle<'static> {
    FontDesc::new(FontFamily::Name(FONT), px * 1.24, FontStyle::Bold).color(&color)
}

pub(super) fn anchored(style: TextStyle<'static>, h: HPos, v: VPos) -> TextStyle<'static> {
    style.pos(Pos::new(h, v))
}

/// Approximate width of `s` at `px` pixels.
/// White mixed towards dark blue by `t` in [0, 1], and the ink that reads
/// on it: the grid plots' cells and scales.
pub(super) fn blue_shade(t: f64) -> (RGBColor, RGBColor) {
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    (
        RGBColor(
            mix(0xff, BLUE_DARK.0),
            mix(0xff, BLUE_DARK.1),
            mix(0xff, BLUE_DARK.2),
        ),
        if t > 0.45 { PAPER } else { INK },
    )
}

/// One cell of a grid plot: its fill, the ink of its text, the text, and
/// its outline.
pub(super) type Cell = (RGBColor, RGBColor, String, ShapeStyle);

/// One row of a grid plot at height `y`: its label right-aligned before
/// `left`, then its cells, each `cell_w` × `cell_h` with a 2-pixel gap.
pub(super) fn grid_row(
    root: &Area,
    label: &str,
    (left, y, cell_w, cell_h): (i32, i32, i32, i32),
    cells: impl IntoIterator<Item = Cell>,
) -> Drawn {
    root.draw(&Text::new(
        label,
        (left - 12, y + cell_h / 2),
        anchored(font(14.0, INK), HPos::Right, VPos::Center),
    ))?;
    for (j, (fill, ink, text, outline)) in cells.into_iter().enumerate() {
        let x = left + cell_w * j as i32;
        let (x0, y0, x1, y1) = (x + 2, y + 2, x + cell_w - 2, y + cell_h - 2);
        root.draw(&Rectangle::new([(x0, y0), (x1, y1)], fill.filled()))?;
        root.draw(&Rectangle::new([(x0, y0), (x1, y1)], outline))?;
        root.draw(&Text::new(
            text,
            (x + cell_w / 2, y + cell_h / 2),
            anchored(font(14.0, ink), HPos::Center, VPos::Center),
        ))?;
    }
    Ok(())
}

/// A grid plot's scale: its caption at (left, y), then one bordered swatch
/// `width` wide per (fill, ink, label), 4 apart. Returns the x after the
/// last swatch.
pub(super) fn swatch_scale(
    root: &Area,
    (left, y): (i32, i32),
    caption: &str,
    swatches: &[(RGBColor, RGBColor, String)],
    width: i32,
) -> Result<i32, DrawingAreaErrorKind<std::io::Error>> {
    root.draw(&Text::new(
        caption,
        (left, y),
        anchored(font(12.0, MUTED), HPos::Left, VPos::Center),
    ))?;
    let mut x = left + text_width(caption, 12.0) as i32 + 12;
    for (fill, ink, label) in swatches {
        root.draw(&Rectangle::new(
            [(x, y - 11), (x + width, y + 11)],
            fill.filled(),
        ))?;
        root.draw(&Rectangle::new(
            [(x, y - 11), (x + width, y + 11)],
            BORDER.stroke_width(1),
        ))?;
        root.draw(&Text::new(
            label.as_str(),
            (x + width / 2, y),
            anchored(font(12.0, *ink), HPos::Center, VPos::Center),
        ))?;
        x += width + 4;
    }
    Ok(x)
}

pub(super) fn text_width(s: &str, px: f64) -> f64 {
    s.chars().count() as f64 * px * CHAR_EM
}

/// A tick label: at most two decimals, trailing zeros dropped, a true minus.
pub(super) fn number(v: f64) -> String {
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
pub(super) fn wrap(label: &str, max_chars: usize) -> Vec<String> {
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

pub(super) fn escape(s: &str) -> String {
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
pub(super) fn render(
    height: u32,
    label: &str,
    desc: &str,
    draw: impl FnOnce(&Area) -> Drawn,
) -> String {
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
pub(super) fn no_data(title: &str, height: u32, what: &str) -> String {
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
pub(super) fn title(root: &Area, text: &str) -> Drawn {
    root.draw(&Text::new(
        text.to_string(),
        (WIDTH as i32 / 2, 22),
        anchored(bold(16.0, INK), HPos::Center, VPos::Center),
    ))
}

/// Space above a chart's plotting area for the title, and for a legend row.
pub(super) const TOP: u32 = 44;
pub(super) const TOP_WITH_LEGEND: u32 = 72;
pub(super) const LEGEND_Y: i32 = 50;

/// Integer ticks from `lo` to `hi` (inclusive), at most about `max` of them,
/// a step of 1, 2 or 5 × 10^k apart (in i128: any two i64 are far apart
/// without overflow).
pub(super) fn integer_ticks(lo: i64, hi: i64, max: i64) -> Vec<f64> {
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
pub(super) fn plottable(v: f64) -> bool {
    v.is_finite() && v.abs() < 1e15
}

/// A linear axis with the ticks given: integer ticks for counts and scores,
/// one tick per condition. (plotters' own `with_key_points` gives an f64 axis
/// that cannot be formatted.)
#[derive(Clone)]
pub(super) struct Ticked {
    pub(super) range: Range<f64>,
    pub(super) ticks: Vec<f64>,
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
pub(super) enum Marker {
    Dot(RGBColor),
    Diamond(RGBColor),
    Line(RGBColor),
}

pub(super) fn draw_marker(root: &Area, marker: Marker, (x, y): (i32, i32)) -> Drawn {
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
pub(super) type Diamond<'a, C> =
    ComposedElement<C, SVGBackend<'a>, Polygon<(i32, i32)>, PathElement<(i32, i32)>>;

pub(super) fn diamond<'a, C>(at: C, fill: RGBColor) -> Diamond<'a, C> {
    EmptyElement::at(at)
        + Polygon::new(vec![(0, -7), (7, 0), (0, 7), (-7, 0)], fill.filled())
        + PathElement::new(
            vec![(0, -7), (7, 0), (0, 7), (-7, 0), (0, -7)],
            INK.stroke_width(1),
        )
}

/// A row of legend entries starting at `(x, y)`.
/// The mesh every plot shares: bold rules only, grey axes, 14 px ink labels.
pub(super) fn house_mesh<'m, 'a, 'b, X: Ranged, Y: Ranged>(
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
pub(super) fn below_legend<'a, 'b>(root: &'a Area<'b>) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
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

/// The title of a plot with a legend of `items` under it, left to right
/// (the chart goes [`below_legend`]).
pub(super) fn title_and_legend(root: &Area, text: &str, items: &[(Marker, String)]) -> Drawn {
    title(root, text)?;
    let (mut x, y) = (88, LEGEND_Y);
    for (marker, label) in items {
        draw_marker(root, *marker, (x + 10, y))?;
        root.draw(&Text::new(
            label.clone(),
            (x + 26, y),
            anchored(font(12.0, INK), HPos::Left, VPos::Center),
        ))?;
        x += 26 + text_width(label, 12.0) as i32 + 28;
    }
    Ok(())
}

/// A grid's headings: the rows' title at the corner (right-aligned, left of
/// the grid) and each column's header lines, bottom-aligned over the cells
/// of a grid at `(left, cell width, top)`.
pub(super) fn column_headers(
    root: &Area,
    rows_title: &str,
    headers: &[Vec<String>],
    (left, cell_w, grid_top): (i32, i32, i32),
) -> Drawn {
    root.draw(&Text::new(
        rows_title,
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
    Ok(())
}
