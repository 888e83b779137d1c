//! Method names: `<model>-<acquisition>`, e.g. `uibo-ducb`.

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

    /// The method `method` with acquisition `acquisition`.
    pub const fn of(method: Method, acquisition: AcquisitionKind) -> Self {
        MethodSpec {
            method,
            acquisition,
        }
    }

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

    /// The canonical name (as [`Display`](std::fmt::Display)).
    pub fn name(&self) -> String {
        self.to_string()
    }
}

impl std::fmt::Display for MethodSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}-{}", self.method, self.acquisition)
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
