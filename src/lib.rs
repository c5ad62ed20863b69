//! Exemplar: the driving domain, teaching, and the study server of
//! *Enabling Robots to Communicate Reward Functions*.

pub mod cli;
pub mod driving;
pub mod teaching;
