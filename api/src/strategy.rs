//! The strategy names of `/v1/template` and `/v1/refine`, parsed and
//! written as the wire and the configuration files spell them.

use serde::{Deserialize, Deserializer, Serialize};

/// A template-update strategy as `/v1/template`'s `strategy` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdateStrategyName {
    /// `cem`: the paper's CEM from N(0, I).
    Cem,
    /// `cem_warm`: CEM from the encoder's latent of the current template's best window.
    CemWarm,
    /// `linear:N`: the best of the first N library templates (N ≥ 1).
    Linear(usize),
}

impl std::str::FromStr for UpdateStrategyName {
    type Err = String;

    /// Parses `cem`, `cem_warm` or `linear:N`; the error says what is accepted.
    fn from_str(name: &str) -> Result<Self, String> {
        match name {
            "cem" => Ok(Self::Cem),
            "cem_warm" => Ok(Self::CemWarm),
            other => match other.strip_prefix("linear:").map(str::parse::<usize>) {
                Some(Ok(n)) if n > 0 => Ok(Self::Linear(n)),
                _ => Err(format!("strategy {other:?}: use cem, cem_warm or linear:N (e.g. linear:150)")),
            },
        }
    }
}

/// A refine strategy as `/v1/refine`'s `strategy` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefineStrategyName {
    /// `cem`: the paper's CEM from N(0, I) per proposal.
    Cem,
    /// `cem_warm`: CEM from the encoder's latent of each proposal's window.
    CemWarm,
    /// `reconstruction`: encode the window, decode its mean, score that.
    Reconstruction,
    /// `none`: YOLO alone.
    None,
}

impl std::str::FromStr for RefineStrategyName {
    type Err = String;

    /// Parses `cem_warm`, `cem`, `reconstruction` or `none`; the error says
    /// what is accepted.
    fn from_str(name: &str) -> Result<Self, String> {
        match name {
            "cem" => Ok(Self::Cem),
            "cem_warm" => Ok(Self::CemWarm),
            "reconstruction" => Ok(Self::Reconstruction),
            "none" => Ok(Self::None),
            other => Err(format!("strategy {other:?}: use cem_warm, cem, reconstruction or none")),
        }
    }
}

impl std::fmt::Display for UpdateStrategyName {
    /// The name `FromStr` parses: `cem`, `cem_warm` or `linear:N`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Cem => f.write_str("cem"),
            Self::CemWarm => f.write_str("cem_warm"),
            Self::Linear(n) => write!(f, "linear:{n}"),
        }
    }
}

impl std::fmt::Display for RefineStrategyName {
    /// The name `FromStr` parses.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Cem => "cem",
            Self::CemWarm => "cem_warm",
            Self::Reconstruction => "reconstruction",
            Self::None => "none",
        })
    }
}

/// Serde by name (`Display` and `FromStr`), for configuration files.
macro_rules! serde_by_name {
    ($($t:ty),*) => {$(
        impl Serialize for $t {
            fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                serializer.collect_str(self)
            }
        }
        impl<'de> Deserialize<'de> for $t {
            fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                String::deserialize(deserializer)?.parse().map_err(serde::de::Error::custom)
            }
        }
    )*};
}
serde_by_name!(UpdateStrategyName, RefineStrategyName);
