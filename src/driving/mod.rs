//! The driving domain (paper §4): the environment grid, bicycle dynamics,
//! reward features, the trajectory optimizer, per-environment trajectory
//! libraries, strategy classification, and the precompute with its cache.
//! Pure: no I/O except the cache module.

pub mod cache;
pub mod describe;
pub mod dynamics;
pub mod env;
pub mod features;
pub mod gap;
pub mod hypotheses;
pub mod ilqr;
pub mod library;
pub mod optimize;
pub mod params;
pub mod strategy;
