//! The participant's typed attributes: where they came from (platform),
//! which pool they count in (mode), and where they are (status). Stored as
//! their `name()` (the database's CHECK constraints list the same words);
//! `store` maps them for sqlx.

use crate::text_enum::text_enum;

text_enum! {
    /// Where a participant came from.
    Platform {
        Mturk = "mturk",
        Prolific = "prolific",
        /// A direct link (`/?direct=1`): the experimenter trying the study.
        Direct = "direct",
    }
}

text_enum! {
    /// Which pool a participant counts in: sandbox, live and debug are
    /// balanced, analysed and exported apart.
    Mode {
        /// MTurk's sandbox (`turkSubmitTo` is the sandbox host).
        Sandbox = "sandbox",
        Live = "live",
        Debug = "debug",
    }
}

text_enum! {
    /// Where a participant is in the study.
    Status {
        InProgress = "in_progress",
        Completed = "completed",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_refused_with_the_allowed_ones() {
        for &m in Mode::ALL {
            assert_eq!(m.name().parse::<Mode>(), Ok(m));
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{m}\""));
        }
        for &p in Platform::ALL {
            assert_eq!(p.name().parse::<Platform>(), Ok(p));
        }
        assert_eq!("completed".parse::<Status>(), Ok(Status::Completed));
        let e = "Live".parse::<Mode>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "\"Live\" is not a Mode (one of: sandbox, live, debug)"
        );
    }
}
