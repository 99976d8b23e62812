//! The placing motion as the simulator reports it: its phases, and how it ended.

use serde::Serialize;

/// A phase of the placing motion, in order; written in lower case (`"lower"`) to a
/// sample's `dc_phase`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// The arm extends over the destination.
    Extend,
    /// The hand lowers the target to its release height (or first support).
    Lower,
    /// The hand holds still after releasing the target.
    Release,
    /// The hand lifts and the arm retracts.
    Retract,
    /// Everything comes to rest.
    Rest,
}

impl Phase {
    /// Every phase, in the motion's order.
    pub const ALL: [Phase; 5] = [
        Phase::Extend,
        Phase::Lower,
        Phase::Release,
        Phase::Retract,
        Phase::Rest,
    ];

    /// Its place in [`Phase::ALL`] (and in `Outcome::phase_peak`).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Its name, as written to a sample's extras.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Extend => "extend",
            Phase::Lower => "lower",
            Phase::Release => "release",
            Phase::Retract => "retract",
            Phase::Rest => "rest",
        }
    }
}

/// How the arm's motion ended; written in lower case to a sample's `arm_result`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ArmResult {
    /// The hand kept to its path.
    Placed,
    /// The hand fell more than 5 cm behind its path while extending (an obstacle held it).
    Stalled,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_are_in_order_and_written_by_name() {
        for (i, p) in Phase::ALL.into_iter().enumerate() {
            assert_eq!(p.index(), i);
            assert_eq!(serde_json::to_value(p).unwrap(), p.name());
            // The privileged labels read the word back (ponnet-domain keeps its own list).
            let read = ponnet_domain::DcPhase::from_extra(&serde_json::to_value(p).unwrap());
            assert_eq!(read, Some(ponnet_domain::DcPhase::ALL[i + 1]), "{p:?}");
        }
        assert_eq!(
            ponnet_domain::DcPhase::from_extra(&serde_json::Value::Null),
            Some(ponnet_domain::DcPhase::None)
        );
        assert_eq!(serde_json::to_value(ArmResult::Stalled).unwrap(), "stalled");
        assert_eq!(serde_json::to_value(ArmResult::Placed).unwrap(), "placed");
    }
}
