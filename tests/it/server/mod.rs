//! Integration tests of the study server: each drives a real server on a
//! port of 127.0.0.1 with a fresh database and a reduced domain.

mod admin;
mod admin_exports;
mod admin_fit;
mod admin_limits;
mod answers;
mod approvals;
mod balance;
mod clock;
mod docker;
mod faults;
mod hardening;
pub mod helpers;
mod hostile;
mod journey;
mod pages;
mod refusals;
mod simulate;
mod startup;
mod texts;
