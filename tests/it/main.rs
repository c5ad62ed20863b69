//! The integration tests, one binary (one link instead of nine): a module
//! per area. The headless-browser tests are apart, in `tests/browser/`.
//!
//! Tiers: `cargo test --release` runs everything here but the tests marked
//! `#[ignore = "slow: …"]` (the full grid, the large crash test, …);
//! `cargo test --release -- --include-ignored` runs those too, as `.ci/run`
//! does.

mod cache;
mod cli;
mod cli_fit;
mod cli_teaching;
mod crash;
mod domain;
mod every5;
mod faults;
mod fit;
mod go_live;
mod one_server;
mod refinement;
mod scenes;
mod server;
mod stats;
mod teaching;

use server::helpers;
