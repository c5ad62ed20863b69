//! Exemplar: the driving domain, teaching, and the study server of
//! *Enabling Robots to Communicate Reward Functions*.

pub mod cli;
pub mod config;
pub mod driving;
pub mod preflight;
pub mod quantile;
pub mod seeded;
pub mod simulate;
pub mod store;
pub mod study;
pub mod teaching;
pub mod text_enum;
pub mod web;
pub mod writable;
