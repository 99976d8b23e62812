//! The named configurations: the paper's table rows and the CPU-sized presets, as a type.

use std::fmt;
use std::str::FromStr;

use crate::PonNetConfig;

/// A named [`PonNetConfig`]: `--preset` on the command line, a row of `ponnet ablate`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Preset(usize);

impl Preset {
    /// Every preset, in [`PonNetConfig::preset_names`] order.
    pub fn all() -> impl Iterator<Item = Preset> {
        (0..PonNetConfig::preset_names().len()).map(Preset)
    }

    /// The paper's Table "results" rows (type1-rgb … type4, ponnet), in order.
    pub fn paper_rows() -> impl Iterator<Item = Preset> {
        Self::all().take(PonNetConfig::paper_rows().len())
    }

    /// The preset's name (`type1-rgb`, `ponnet`, `small` …).
    pub fn name(self) -> &'static str {
        PonNetConfig::preset_names()[self.0]
    }

    /// Its configuration.
    pub fn config(self) -> PonNetConfig {
        PonNetConfig::preset(self.name()).expect("every listed name is a preset")
    }
}

impl FromStr for Preset {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let names = PonNetConfig::preset_names();
        names
            .iter()
            .position(|n| *n == s.trim())
            .map(Preset)
            .ok_or_else(|| format!("unknown preset '{s}'; one of {}", names.join(", ")))
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses_round_trips_and_builds() {
        for p in Preset::all() {
            assert_eq!(p.name().parse::<Preset>(), Ok(p));
            assert!(p.config().check().is_ok(), "{p}");
        }
        assert_eq!(Preset::paper_rows().count(), 11);
        assert_eq!(Preset::paper_rows().last().unwrap().name(), "ponnet");
        let err = "typo".parse::<Preset>().unwrap_err();
        assert!(err.contains("'typo'") && err.contains("small"), "{err}");
    }
}
