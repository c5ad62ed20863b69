//! Fig. 2: the training examples of each condition per strategy.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::draw::*;

/// One condition's count of training examples per strategy (Fig. 2), in the
/// order of the strategy labels passed to [`strategy_grid`].
#[derive(Debug, Clone, PartialEq)]
pub struct StrategyRow {
    pub label: String,
    pub counts: Vec<usize>,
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
    let grid = Grid::new(rows, strategies);
    render(
        grid.height,
        &format!("{TITLE}: number of training examples of each strategy, per condition"),
        &describe(rows, strategies),
        |root| {
            title(root, TITLE)?;
            grid.draw_headings(root)?;
            for (i, row) in rows.iter().enumerate() {
                grid.draw_row(root, i, row)?;
            }
            grid.draw_scale(root)
        },
    )
}

/// The grid's description: every condition's count per strategy as text.
fn describe(rows: &[StrategyRow], strategies: &[&str]) -> String {
    rows.iter()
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
        .join(" ")
}

/// Height of a cell of the grid (px).
const CELL_H: i32 = 40;

/// The grid's layout, worked out before drawing: the colour scale, the
/// cells' size, the wrapped headers and where the grid starts and ends.
struct Grid {
    cols: usize,
    /// The count shaded darkest: 4 or the largest, whichever is more.
    scale: usize,
    /// The grid's left edge (px), right of the conditions' labels.
    left: i32,
    cell_w: i32,
    headers: Vec<Vec<String>>,
    grid_top: i32,
    grid_bottom: i32,
    height: u32,
}

impl Grid {
    fn new(rows: &[StrategyRow], strategies: &[&str]) -> Grid {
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
        let max_chars = ((cell_w - 4) as f64 / (12.0 * CHAR_EM)).floor() as usize;
        let headers: Vec<Vec<String>> = strategies.iter().map(|s| wrap(s, max_chars)).collect();
        let header_lines = headers.iter().map(Vec::len).max().unwrap_or(1) as i32;
        let grid_top = 48 + 20 + header_lines * 15 + 8;
        let grid_bottom = grid_top + rows.len() as i32 * CELL_H;
        let height = (grid_bottom + 64) as u32;
        Grid {
            cols,
            scale,
            left,
            cell_w,
            headers,
            grid_top,
            grid_bottom,
            height,
        }
    }

    /// A cell's fill for `count`, from white to dark blue, and the ink that
    /// reads on it.
    fn shade(&self, count: usize) -> (RGBColor, RGBColor) {
        blue_shade(count as f64 / self.scale as f64)
    }

    /// Both axes' titles and the strategies' headers over their columns.
    fn draw_headings(&self, root: &Area) -> Drawn {
        let (left, cell_w, grid_top) = (self.left, self.cell_w, self.grid_top);
        let grid_w = cell_w * self.cols as i32;
        root.draw(&Text::new(
            "Strategy of the example",
            (left + grid_w / 2, 52),
            anchored(font(14.0, INK), HPos::Center, VPos::Center),
        ))?;
        column_headers(root, "Condition", &self.headers, (left, cell_w, grid_top))
    }

    /// Row `i`: the condition's label, then a shaded cell per strategy with
    /// its count ("–" where the count is missing).
    fn draw_row(&self, root: &Area, i: usize, row: &StrategyRow) -> Drawn {
        let y = self.grid_top + CELL_H * i as i32;
        let cells = (0..self.cols).map(|j| {
            let (fill, ink, text) = match row.counts.get(j) {
                Some(&c) => {
                    let (fill, ink) = self.shade(c);
                    (fill, if c == 0 { GREY } else { ink }, c.to_string())
                }
                None => (PAPER, GREY, "\u{2013}".to_string()),
            };
            (fill, ink, text, BORDER.stroke_width(1))
        });
        let at = (self.left, y, self.cell_w, CELL_H);
        grid_row(root, &row.label, at, cells)
    }

    /// The scale under the grid: a few swatches from 0 to the darkest.
    fn draw_scale(&self, root: &Area) -> Drawn {
        let scale = self.scale;
        let steps: Vec<usize> = if scale <= 8 {
            (0..=scale).collect()
        } else {
            (0..=4).map(|k| k * scale / 4).collect()
        };
        let swatches: Vec<_> = steps
            .into_iter()
            .map(|c| {
                let (fill, ink) = self.shade(c);
                (fill, if c == 0 { GREY } else { ink }, c.to_string())
            })
            .collect();
        let at = (self.left, self.grid_bottom + 30);
        swatch_scale(root, at, "Examples per cell (count):", &swatches, 26)?;
        Ok(())
    }
}
