//! The study (DESIGN §5): its conditions, the plan of what each condition
//! shows, the journey of one participant through the steps, scoring, and
//! the statistics of the live analysis.
//! Pure: no HTTP, no SQL.

pub mod analysis;
pub mod approvals;
pub mod fit;
pub mod journey;
pub mod kinds;
pub mod plan;
pub mod scoring;
pub mod snapshot;
pub mod stats;

/// The nine conditions of DESIGN §5: the teaching layer's, shared so that a
/// condition means one thing from selection to the database.
pub use crate::teaching::{Condition, UnknownCondition};
pub use crate::text_enum::UnknownValue;
pub use kinds::{Mode, Platform, Status};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn condition_names_round_trip() {
        for c in Condition::ALL {
            assert_eq!(c.name().parse::<Condition>(), Ok(c));
        }
        assert!("noise".parse::<Condition>().is_err());
    }
}
