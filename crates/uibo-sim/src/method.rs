//! Method names: `<model>-<acquisition>`, e.g. `uibo-ducb`, optionally followed by a
//! localisation-awareness suffix (beyond the paper, docs/method.md §9, [`Awareness`]):
//! `-arrival` (the planner knows the localisation it will have on arrival, the experiment's
//! [`arrival_model`](crate::localisation::arrival_model)) or `-aware` (that, and targets are
//! valued by the variance reduction an observation there would bring).

use uibo_core::planner::{AcquisitionKind, Method};

use crate::error::{Error, Result};

/// What a method knows about the localisation it will have on arrival (beyond the paper).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Awareness {
    /// The paper's: one constant query covariance `Σ_x` (`noise.query_std`).
    #[default]
    None,
    /// `-arrival`: the arrival model's per-target covariances.
    Arrival,
    /// `-aware`: the arrival model and the variance-reduction information term.
    Full,
}

impl Awareness {
    /// The name suffix: empty, `-arrival` or `-aware`.
    pub const fn suffix(self) -> &'static str {
        match self {
            Awareness::None => "",
            Awareness::Arrival => "-arrival",
            Awareness::Full => "-aware",
        }
    }
}

/// A method of the experiment: which model/query treatment and which acquisition. Written and
/// read (serde, `FromStr`, `Display`) as its name, e.g. `uibo-ducb`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct MethodSpec {
    /// BO (point GP), UBO (point GP, unscented queries) or UIBO (uncertain-input GP).
    pub method: Method,
    /// DUCB, ES (pure exploration), UCB or EI.
    pub acquisition: AcquisitionKind,
    /// What it knows about the localisation on arrival.
    pub awareness: Awareness,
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

    /// The method `method` with acquisition `acquisition` (not aware).
    pub const fn of(method: Method, acquisition: AcquisitionKind) -> Self {
        MethodSpec {
            method,
            acquisition,
            awareness: Awareness::None,
        }
    }

    /// Parses `bo-ducb`, `ubo-es`, `uibo-ei`, `uibo-ducb-aware`, `uibo-ducb-arrival`, ….
    pub fn parse(name: &str) -> Result<Self> {
        let unknown = || Error::UnknownMethod(name.into());
        let (base, awareness) = [Awareness::Full, Awareness::Arrival]
            .into_iter()
            .find_map(|a| name.strip_suffix(a.suffix()).map(|b| (b, a)))
            .unwrap_or((name, Awareness::None));
        let (m, a) = base.split_once('-').ok_or_else(unknown)?;
        let method: Method = m.parse().map_err(|_| unknown())?;
        let acquisition: AcquisitionKind = a.parse().map_err(|_| unknown())?;
        Ok(MethodSpec {
            method,
            acquisition,
            awareness,
        })
    }

    /// The canonical name (as [`Display`](std::fmt::Display)).
    pub fn name(&self) -> String {
        self.to_string()
    }
}

impl std::fmt::Display for MethodSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}-{}{}",
            self.method,
            self.acquisition,
            self.awareness.suffix()
        )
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
    fn method_names_parse_and_round_trip() {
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
            "uibo-ducb-arrival",
        ] {
            assert_eq!(MethodSpec::parse(name).unwrap().name(), name);
        }
        let awareness = |n| MethodSpec::parse(n).unwrap().awareness;
        assert_eq!(awareness("uibo-es-aware"), Awareness::Full);
        assert_eq!(awareness("uibo-ducb-arrival"), Awareness::Arrival);
        assert_eq!(awareness("uibo-es"), Awareness::None);
        for bad in [
            "uibo",
            "xbo-ducb",
            "bo-foo",
            "",
            "uibo-aware",
            "uibo-ducb-aware-aware",
            "uibo-ducb-arrival-aware",
        ] {
            assert!(
                matches!(MethodSpec::parse(bad), Err(Error::UnknownMethod(_))),
                "{bad}"
            );
        }
    }
}
