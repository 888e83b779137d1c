//! Method names: `<model>-<acquisition>`, e.g. `uibo-ducb`, optionally followed by `-aware`
//! (beyond the paper): the planner knows the localisation it will have on arrival (the
//! experiment's [`arrival_model`](crate::localisation::arrival_model)) and values targets by
//! the variance reduction an observation there would bring (docs/method.md §9).

use uibo_core::planner::{AcquisitionKind, Method};

use crate::error::{Error, Result};

/// A method of the experiment: which model/query treatment and which acquisition. Written and
/// read (serde, `FromStr`, `Display`) as its name, e.g. `uibo-ducb`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct MethodSpec {
    /// BO (point GP), UBO (point GP, unscented queries) or UIBO (uncertain-input GP).
    pub method: Method,
    /// DUCB, ES (pure exploration), UCB or EI.
    pub acquisition: AcquisitionKind,
    /// Localisation-aware: the arrival model and the variance-reduction information term.
    pub aware: bool,
}

impl MethodSpec {
    /// The reference of the relative-vibration metric (Table 1): `bo-es`.
    pub const REFERENCE: MethodSpec = MethodSpec::of(Method::Bo, AcquisitionKind::Es);

    /// The six methods of the paper's Table 1, in its order: `bo-ducb`, `ubo-ducb`,
    /// `uibo-ducb`, `bo-es`, `ubo-es`, `uibo-es`.
    pub const PAPER: [MethodSpec; 6] = [
        MethodSpec::of(Method::Bo, AcquisitionKind::Ducb),
        MethodSpec::of(Method::Ubo, AcquisitionKind::Ducb),
        MethodSpec::of(Method::Uibo, AcquisitionKind::Ducb),
        MethodSpec::of(Method::Bo, AcquisitionKind::Es),
        MethodSpec::of(Method::Ubo, AcquisitionKind::Es),
        MethodSpec::of(Method::Uibo, AcquisitionKind::Es),
    ];

    /// The localisation-aware methods (beyond the paper): `uibo-ducb-aware`, `uibo-es-aware`.
    pub const AWARE: [MethodSpec; 2] = [
        MethodSpec::of(Method::Uibo, AcquisitionKind::Ducb).aware(),
        MethodSpec::of(Method::Uibo, AcquisitionKind::Es).aware(),
    ];

    /// The method `method` with acquisition `acquisition` (not aware).
    pub const fn of(method: Method, acquisition: AcquisitionKind) -> Self {
        MethodSpec {
            method,
            acquisition,
            aware: false,
        }
    }

    /// The same method, localisation-aware.
    pub const fn aware(mut self) -> Self {
        self.aware = true;
        self
    }

    /// Parses `bo-ducb`, `ubo-es`, `uibo-ei`, `uibo-ducb-aware`, ….
    pub fn parse(name: &str) -> Result<Self> {
        let unknown = || Error::UnknownMethod(name.into());
        let (base, aware) = match name.strip_suffix("-aware") {
            Some(base) => (base, true),
            None => (name, false),
        };
        let (m, a) = base.split_once('-').ok_or_else(unknown)?;
        let method: Method = m.parse().map_err(|_| unknown())?;
        let acquisition: AcquisitionKind = a.parse().map_err(|_| unknown())?;
        Ok(MethodSpec {
            method,
            acquisition,
            aware,
        })
    }

    /// The canonical name (as [`Display`](std::fmt::Display)).
    pub fn name(&self) -> String {
        self.to_string()
    }
}

impl std::fmt::Display for MethodSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}-{}", self.method, self.acquisition)?;
        if self.aware {
            f.write_str("-aware")?;
        }
        Ok(())
    }
}

impl std::str::FromStr for MethodSpec {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        MethodSpec::parse(name)
    }
}

impl TryFrom<String> for MethodSpec {
    type Error = Error;

    fn try_from(name: String) -> Result<Self> {
        MethodSpec::parse(&name)
    }
}

impl From<MethodSpec> for String {
    fn from(spec: MethodSpec) -> String {
        spec.name()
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
            "uibo-ducb-aware",
            "uibo-es-aware",
            "bo-ducb-aware",
        ] {
            assert_eq!(MethodSpec::parse(name).unwrap().name(), name);
        }
        assert!(MethodSpec::parse("uibo-es-aware").unwrap().aware);
        assert!(!MethodSpec::parse("uibo-es").unwrap().aware);
        for bad in [
            "uibo",
            "xbo-ducb",
            "bo-foo",
            "",
            "uibo-aware",
            "uibo-ducb-aware-aware",
        ] {
            assert!(
                matches!(MethodSpec::parse(bad), Err(Error::UnknownMethod(_))),
                "{bad}"
            );
        }
    }
}
