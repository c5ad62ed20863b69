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

//!
//! - `draw`: what every plot shares (palette, text, root, axes, legend);
//! - `confidence`, `strategy`, `helpful`, `arrivals`: one plot each;
//! - `fit`: the user models' fit (ΔAIC with bootstrap intervals) and the
//!   plan's recovery matrix.

mod arrivals;
mod confidence;
mod draw;
mod fit;
mod helpful;
mod strategy;
#[cfg(test)]
mod tests;

pub use arrivals::arrivals_over_time;
pub use confidence::{ConditionPoint, confidence_by_condition};
pub use fit::{ModelDelta, RecoveryMatrix, model_fit, recovery_matrix};
pub use helpful::helpful_vs_score;
pub use strategy::{StrategyRow, strategy_grid};

/// The media type of a plot served as a download.
pub const CONTENT_TYPE: &str = "image/svg+xml";
