//! Method names: `<model>-<acquisition>`, e.g. `uibo-ducb`.

use uibo_core::planner::{AcquisitionKind, Method};

use crate::error::{Error, Result};

/// A method of the experiment: which model/query treatment and which acquisition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MethodSpec {
    /// BO (point GP), UBO (point GP, unscented queries) or UIBO (uncertain-input GP).
    pub method: Method,
    /// DUCB, ES (pure exploration), UCB or EI.
    pub acquisition: AcquisitionKind,
}

impl MethodSpec {
    /// Parses `bo-ducb`, `ubo-es`, `uibo-ei`, ….
    pub fn parse(name: &str) -> Result<Self> {
        let (m, a) = name
            .split_once('-')
            .ok_or_else(|| Error::UnknownMethod(name.into()))?;
        let method: Method = m.parse().map_err(|_| Error::UnknownMethod(name.into()))?;
        let acquisition: AcquisitionKind =
            a.parse().map_err(|_| Error::UnknownMethod(name.into()))?;
        Ok(MethodSpec {
            method,
            acquisition,
        })
    }

    /// The canonical name.
    pub fn name(&self) -> String {
        format!("{}-{}", self.method, self.acquisition)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_six_paper_methods_parse_and_round_trip() {
        for name in [
            "bo-ducb",
            "ubo-ducb",
            "uibo-ducb",
            "bo-es",
            "ubo-es",
            "uibo-es",
            "uibo-ucb",
            "bo-ei",
        ] {
            assert_eq!(MethodSpec::parse(name).unwrap().name(), name);
        }
        for bad in ["uibo", "xbo-ducb", "bo-foo", ""] {
            assert!(
                matches!(MethodSpec::parse(bad), Err(Error::UnknownMethod(_))),
                "{bad}"
            );
        }
    }
}
