//! The participant's typed attributes: where they came from (platform),
//! which pool they count in (mode), and where they are (status). Stored as
//! their `name()` (the database's CHECK constraints list the same words);
//! `store` maps them for sqlx.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Declares a text-coded enum with `ALL`, `name()`, `Display`, `FromStr`
/// and serde under the same names.
macro_rules! text_enum {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        pub enum $name {
            $($(#[$vm])* #[serde(rename = $text)] $variant),+
        }

        impl $name {
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            pub fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text),+
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }

        impl FromStr for $name {
            type Err = UnknownValue;
            fn from_str(s: &str) -> Result<Self, UnknownValue> {
                match s {
                    $($text => Ok($name::$variant),)+
                    _ => Err(UnknownValue {
                        what: stringify!($name),
                        value: s.to_string(),
                        allowed: vec![$($text),+],
                    }),
                }
            }
        }
    };
}

/// A value that is not one of an enum's names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{value:?} is not a {what} (one of: {})", allowed.join(", "))]
pub struct UnknownValue {
    pub what: &'static str,
    pub value: String,
    pub allowed: Vec<&'static str>,
}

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
