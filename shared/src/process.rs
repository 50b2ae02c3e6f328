//! The finishing processes the cell knows, by name: one closed set shared by the job files,
//! the planner's learner, the executor's simulator and the process physics.

use serde::{Deserialize, Serialize};

/// A finishing process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum ProcessKind {
    /// Drum sanding to a roughness target (chapter 7's first case).
    Sanding,
    /// Pad scrubbing of a stain to a cleaning target (chapter 7's second case).
    Scrubbing,
}

impl ProcessKind {
    /// Every process, in a fixed order.
    pub const ALL: [ProcessKind; 2] = [ProcessKind::Sanding, ProcessKind::Scrubbing];

    /// Its name in files and on the command line ("sanding", "scrubbing").
    pub fn name(self) -> &'static str {
        match self {
            ProcessKind::Sanding => "sanding",
            ProcessKind::Scrubbing => "scrubbing",
        }
    }
}

impl core::fmt::Display for ProcessKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for ProcessKind {
    type Err = String;

    /// From its name; the error lists the names.
    fn from_str(s: &str) -> Result<Self, String> {
        ProcessKind::ALL.into_iter().find(|p| p.name() == s).ok_or_else(|| format!("'{s}' is not a process (sanding, scrubbing)"))
    }
}

#[cfg(test)]
mod tests {
    use super::ProcessKind;

    #[test]
    fn names_round_trip_in_toml_json_and_text() {
        for p in ProcessKind::ALL {
            assert_eq!(p.name().parse::<ProcessKind>(), Ok(p));
            assert_eq!(serde_json::to_string(&p).unwrap(), format!("\"{}\"", p.name()));
        }
        #[derive(serde::Deserialize)]
        struct T {
            p: ProcessKind,
        }
        assert_eq!(toml::from_str::<T>("p = \"scrubbing\"").unwrap().p, ProcessKind::Scrubbing);
        let e = toml::from_str::<T>("p = \"polishing\"").err().unwrap().to_string();
        assert!(e.contains("polishing") && e.contains("sanding"), "{e}");
        assert!("polishing".parse::<ProcessKind>().unwrap_err().contains("'polishing' is not a process"));
    }
}
