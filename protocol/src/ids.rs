//! Identifiers and the per-job split mode: small `Copy` values shared by every message.

use serde::{Deserialize, Serialize};

macro_rules! id {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        pub struct $name(pub u64);

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                // As the number: width and alignment apply (tables line up).
                std::fmt::Display::fmt(&self.0, f)
            }
        }

        impl std::str::FromStr for $name {
            type Err = std::num::ParseIntError;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                s.parse().map(Self)
            }
        }
    };
}

id!(
    /// A job: one scene submitted once. Assigned by the master, increasing from 1.
    JobId
);
id!(
    /// A worker connection's registration. A reconnecting worker gets a new id.
    WorkerId
);
id!(
    /// One assignment of one bucket to one worker. Never reused within a master's
    /// life, so a block from a revoked or expired lease is recognised and dropped.
    LeaseId
);

/// How a job's image is cut into buckets (the paper's three distribution modes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Blocks of pixels, each with all its samples.
    #[default]
    Pixels,
    /// The whole image (or a few large tiles) with a range of sample indices each.
    Samples,
    /// Tiles × passes (a cheap probe pass, then the rest), pass-major, so a coarse
    /// whole image appears early and the probe measures each tile's cost.
    Tiles,
    /// The master chooses (from the samples per pixel; see `rayfarm_master::split`).
    Auto,
}

impl Split {
    /// The word used on the command line and in JSON.
    pub fn word(self) -> &'static str {
        match self {
            Split::Pixels => "pixels",
            Split::Samples => "samples",
            Split::Tiles => "tiles",
            Split::Auto => "auto",
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.word())
    }
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "pixels" => Ok(Split::Pixels),
            "samples" => Ok(Split::Samples),
            "tiles" => Ok(Split::Tiles),
            "auto" => Ok(Split::Auto),
            _ => Err(format!(
                "unknown split {s:?}: expected pixels, samples, tiles or auto"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_words_round_trip() {
        for s in [Split::Pixels, Split::Samples, Split::Tiles, Split::Auto] {
            assert_eq!(s.word().parse::<Split>(), Ok(s));
        }
        assert!("rows".parse::<Split>().unwrap_err().contains("rows"));
    }

    #[test]
    fn ids_display_as_bare_numbers() {
        assert_eq!(JobId(42).to_string(), "42");
        assert_eq!("42".parse::<JobId>().unwrap(), JobId(42));
        // Width and alignment apply, as to the number: the status tables line up.
        assert_eq!(format!("{:>4}|{:<3}|", JobId(7), WorkerId(2)), "   7|2  |");
    }
}
