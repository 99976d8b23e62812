//! The paper's four collision types: one enum for the simulator's labels, the dataset's
//! per-type labels, the model's per-type heads and every per-type report.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// A damaging collision's type, by the pair of objects that touched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum CollisionType {
    /// Arm–obstacle.
    AO,
    /// Target–obstacle.
    TO,
    /// Obstacle–obstacle.
    OO,
    /// Obstacle–destination or floor.
    OD,
}

impl CollisionType {
    /// All four, in label order (the order of [`Labels::types`](crate::Labels::types) and of
    /// the model's per-type heads).
    pub const ALL: [CollisionType; 4] = [Self::AO, Self::TO, Self::OO, Self::OD];

    /// Position in [`CollisionType::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The paper's abbreviation: `AO`, `TO`, `OO`, `OD`.
    pub fn name(self) -> &'static str {
        match self {
            Self::AO => "AO",
            Self::TO => "TO",
            Self::OO => "OO",
            Self::OD => "OD",
        }
    }
}

impl fmt::Display for CollisionType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for CollisionType {
    type Err = crate::parse::ParseError;

    /// Parses `AO`, `TO`, `OO` or `OD` (any case).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|t| t.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| crate::parse::ParseError::Unknown {
                what: "collision type",
                value: s.to_string(),
                choices: "AO, TO, OO, OD",
            })
    }
}
