//! Integration tests of the study server: each drives a real server on a
//! port of 127.0.0.1 with a fresh database and a reduced domain.

mod balance;
mod helpers;
mod journey;
mod refusals;
mod startup;
