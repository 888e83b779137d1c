//! Localisation: what the robot believes about where it is.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Result, invalid};

/// An axis-aligned rectangle (box) where GPS is denied.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// Lower corner.
    pub lower: Vec<f64>,
    /// Upper corner.
    pub upper: Vec<f64>,
}

impl Zone {
    /// Whether `x` lies inside the zone (boundary included).
    pub fn contains(&self, x: &[f64]) -> bool {
        x.iter()
            .zip(self.lower.iter().zip(&self.upper))
            .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
    }
}

/// How localisation errors arise.
#[derive(Debug, Clone, PartialEq)]
pub enum LocalisationModel {
    /// The paper's model: every estimate is the true position plus independent
    /// `N(0, std² I)` noise, and the reported covariance is `std² I`.
    Isotropic {
        /// Error std per coordinate.
        std: f64,
    },
    /// Heteroscedastic localisation (docs/method.md §6.2). Outside the zones a GPS fix gives
    /// independent `N(0, gps_std² I)` errors. Inside, the error is a random walk whose covariance
    /// grows by `growth_per_metre · I` per unit distance driven, starting from the last fix; the
    /// reported covariance is the walk's current covariance, so errors are drawn from exactly the
    /// covariance the localiser reports.
    GpsDenied {
        /// Error std with a GPS fix.
        gps_std: f64,
        /// Variance added per unit distance inside a zone.
        growth_per_metre: f64,
        /// The GPS-denied zones.
        zones: Vec<Zone>,
        /// Integration step along the path (distance units).
        step: f64,
    },
}

impl LocalisationModel {
    /// Validates the parameters (`key` prefixes error messages, e.g. `noise`).
    pub fn validate(&self, dim: usize) -> Result<()> {
        match self {
            LocalisationModel::Isotropic { std } => {
                if !(std.is_finite() && *std >= 0.0) {
                    return Err(invalid(
                        "noise.localisation_std",
                        std,
                        "must be finite and ≥ 0",
                    ));
                }
            }
            LocalisationModel::GpsDenied {
                gps_std,
                growth_per_metre,
                zones,
                step,
            } => {
                if !(gps_std.is_finite() && *gps_std >= 0.0) {
                    return Err(invalid(
                        "localisation.gps_std",
                        gps_std,
                        "must be finite and ≥ 0",
                    ));
                }
                if !(growth_per_metre.is_finite() && *growth_per_metre >= 0.0) {
                    return Err(invalid(
                        "localisation.growth_per_metre",
                        growth_per_metre,
                        "must be finite and ≥ 0",
                    ));
                }
                if !(step.is_finite() && *step > 0.0) {
                    return Err(invalid("localisation.step", step, "must be finite and > 0"));
                }
                for (i, z) in zones.iter().enumerate() {
                    if z.lower.len() != dim || z.upper.len() != dim {
                        return Err(invalid(
                            &format!("localisation.zones[{i}]"),
                            format!("{z:?}"),
                            "corners must have the domain's dimension",
                        ));
                    }
                    if z.lower
                        .iter()
                        .zip(&z.upper)
                        .any(|(l, u)| !(l.is_finite() && u.is_finite() && l <= u))
                    {
                        return Err(invalid(
                            &format!("localisation.zones[{i}]"),
                            format!("{z:?}"),
                            "need finite lower ≤ upper",
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

/// The localiser's state along one robot run.
#[derive(Debug, Clone)]
pub struct Localiser {
    model: LocalisationModel,
    error: Vec<f64>,
    variance: f64,
    fixed: bool,
}

fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

/// The integration points of the straight path `from → to` (`ceil(length / step)` equal steps,
/// at least one, ending at `to`) with the step length: where [`Localiser::travel`] updates the
/// walk, and where [`GpsDeniedArrival`] predicts it.
fn path_samples<'a>(
    from: &'a [f64],
    to: &'a [f64],
    step: f64,
) -> impl Iterator<Item = (Vec<f64>, f64)> + 'a {
    let length = from
        .iter()
        .zip(to)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let steps = (length / step).ceil().max(1.0) as usize;
    let delta = length / steps as f64;
    (1..=steps).map(move |s| {
        let t = s as f64 / steps as f64;
        let p = from.iter().zip(to).map(|(a, b)| a + t * (b - a)).collect();
        (p, delta)
    })
}

/// The GPS-denied rule for the variance at one path sample (of length `delta`), shared by the
/// localiser and its predictor: inside a zone the walk (re)starts at `gps_var` when it was at a
/// fix and grows by `growth · delta`; outside, it is at a fix with `gps_var`. Returns, inside a
/// zone, whether the walk restarted here; `None` outside.
fn walk_step(
    fixed: &mut bool,
    variance: &mut f64,
    inside: bool,
    delta: f64,
    gps_var: f64,
    growth: f64,
) -> Option<bool> {
    if !inside {
        *fixed = true;
        *variance = gps_var;
        return None;
    }
    let restarted = *fixed;
    if restarted {
        *variance = gps_var;
        *fixed = false;
    }
    *variance += growth * delta;
    Some(restarted)
}

/// The arrival covariance of [`LocalisationModel::GpsDenied`] as the planner can know it
/// (a robot with a prior map of GNSS coverage): the variance the localiser will report on
/// arrival, `v·I`, computed along the straight path by the localiser's own rule. Starting from
/// the current estimate `from`: outside every zone the walk is at a fix (`v = gps_std²`); inside
/// one it continues from the current variance (the mean of `from_cov`'s diagonal). At each
/// path sample inside a zone `v` grows by `growth_per_metre · Δ` (starting from `gps_std²` when
/// the robot enters a zone from a fix); outside, `v` returns to `gps_std²`.
///
/// The prediction is exact for the simulator's localiser when the robot drives the planned
/// straight path (it is deterministic given the path); execution noise bends the true path.
///
/// As an [`ArrivalCovariance`](uibo_core::arrival::ArrivalCovariance): `Σ_e(x) = v I` and
/// `Σ_q(x) = (σ_exec² + v) I`, the recorded position being the target plus the execution
/// error (`N(0, σ_exec² I)`, [`GpsDeniedArrival::with_execution_std`]) plus the localisation
/// error (`N(0, v I)`).
#[derive(Debug, Clone, PartialEq)]
pub struct GpsDeniedArrival {
    dim: usize,
    execution_var: f64,
    gps_std: f64,
    growth_per_metre: f64,
    zones: Vec<Zone>,
    step: f64,
}

impl GpsDeniedArrival {
    /// The predictor of a validated [`LocalisationModel::GpsDenied`] in dimension `dim`
    /// (`None` for another model).
    pub fn of(model: &LocalisationModel, dim: usize) -> Option<Self> {
        match model {
            LocalisationModel::GpsDenied {
                gps_std,
                growth_per_metre,
                zones,
                step,
            } => Some(GpsDeniedArrival {
                dim,
                execution_var: 0.0,
                gps_std: *gps_std,
                growth_per_metre: *growth_per_metre,
                zones: zones.clone(),
                step: *step,
            }),
            LocalisationModel::Isotropic { .. } => None,
        }
    }

    /// The same predictor for a robot whose execution error has std `std` per coordinate.
    pub fn with_execution_std(mut self, std: f64) -> Self {
        self.execution_var = std * std;
        self
    }

    fn in_zone(&self, x: &[f64]) -> bool {
        self.zones.iter().any(|z| z.contains(x))
    }

    /// The variance `v` reported on arrival (see the type's docs).
    pub fn arrival_variance(&self, from: &[f64], from_variance: f64, target: &[f64]) -> f64 {
        let floor = self.gps_std * self.gps_std;
        let mut fixed = !self.in_zone(from);
        let mut variance = if fixed { floor } else { from_variance };
        for (p, delta) in path_samples(from, target, self.step) {
            let inside = self.in_zone(&p);
            walk_step(
                &mut fixed,
                &mut variance,
                inside,
                delta,
                floor,
                self.growth_per_metre,
            );
        }
        variance
    }
}

impl uibo_core::arrival::ArrivalCovariance for GpsDeniedArrival {
    fn dim(&self) -> usize {
        self.dim
    }

    fn arrival_covariance(
        &self,
        from: &[f64],
        from_cov: &nalgebra::DMatrix<f64>,
        target: &[f64],
    ) -> nalgebra::DMatrix<f64> {
        let n = from_cov.nrows().max(1) as f64;
        let from_variance = from_cov.diagonal().sum() / n;
        let v = self.arrival_variance(from, from_variance, target);
        nalgebra::DMatrix::from_diagonal_element(self.dim, self.dim, v)
    }

    fn query_covariance(
        &self,
        from: &[f64],
        from_cov: &nalgebra::DMatrix<f64>,
        target: &[f64],
    ) -> nalgebra::DMatrix<f64> {
        let mut c = self.arrival_covariance(from, from_cov, target);
        for q in 0..self.dim {
            c[(q, q)] += self.execution_var;
        }
        c
    }
}

/// The arrival model of [`LocalisationModel::Isotropic`]: the same everywhere, `Σ_e = std² I`
/// and `Σ_q = (σ_exec² + std²) I`.
#[derive(Debug, Clone, PartialEq)]
pub struct IsotropicArrival {
    estimate: nalgebra::DMatrix<f64>,
    query: nalgebra::DMatrix<f64>,
}

impl uibo_core::arrival::ArrivalCovariance for IsotropicArrival {
    fn dim(&self) -> usize {
        self.estimate.nrows()
    }

    fn arrival_covariance(
        &self,
        _: &[f64],
        _: &nalgebra::DMatrix<f64>,
        _: &[f64],
    ) -> nalgebra::DMatrix<f64> {
        self.estimate.clone()
    }

    fn query_covariance(
        &self,
        _: &[f64],
        _: &nalgebra::DMatrix<f64>,
        _: &[f64],
    ) -> nalgebra::DMatrix<f64> {
        self.query.clone()
    }
}

/// What a localisation-aware planner is told about `model` in dimension `dim` for a robot with
/// execution error std `execution_std`: [`GpsDeniedArrival`] (the zone map) or
/// [`IsotropicArrival`].
pub fn arrival_model(
    model: &LocalisationModel,
    dim: usize,
    execution_std: f64,
) -> uibo_core::arrival::ArrivalModel {
    use uibo_core::arrival::ArrivalModel;
    if let Some(m) = GpsDeniedArrival::of(model, dim) {
        return ArrivalModel::new(m.with_execution_std(execution_std));
    }
    let std = match model {
        LocalisationModel::Isotropic { std } => *std,
        LocalisationModel::GpsDenied { gps_std, .. } => *gps_std,
    };
    let eye = nalgebra::DMatrix::identity(dim, dim);
    ArrivalModel::new(IsotropicArrival {
        estimate: &eye * (std * std),
        query: &eye * (std * std + execution_std * execution_std),
    })
}

impl Localiser {
    /// A localiser in dimension `dim` that starts with a fix at `start_in_world`.
    pub fn new(model: LocalisationModel, dim: usize, start_in_world: &[f64]) -> Self {
        let variance = match &model {
            LocalisationModel::Isotropic { std } => std * std,
            LocalisationModel::GpsDenied { gps_std, .. } => gps_std * gps_std,
        };
        let mut loc = Localiser {
            model,
            error: vec![0.0; dim],
            variance,
            fixed: true,
        };
        loc.fixed = !loc.in_zone(start_in_world);
        loc
    }

    fn in_zone(&self, x: &[f64]) -> bool {
        match &self.model {
            LocalisationModel::Isotropic { .. } => false,
            LocalisationModel::GpsDenied { zones, .. } => zones.iter().any(|z| z.contains(x)),
        }
    }

    /// Advances the error state as the robot drives in a straight line between two true
    /// positions (a no-op for the isotropic model).
    pub fn travel<R: Rng + ?Sized>(
        &mut self,
        from_in_world: &[f64],
        to_in_world: &[f64],
        rng: &mut R,
    ) {
        let LocalisationModel::GpsDenied {
            gps_std,
            growth_per_metre,
            step,
            ..
        } = self.model.clone()
        else {
            return;
        };
        let gps_var = gps_std * gps_std;
        for (p, delta) in path_samples(from_in_world, to_in_world, step) {
            let inside = self.in_zone(&p);
            let step = walk_step(
                &mut self.fixed,
                &mut self.variance,
                inside,
                delta,
                gps_var,
                growth_per_metre,
            );
            if let Some(restarted) = step {
                if restarted {
                    // leaving GPS: the walk starts from a fix error
                    for e in self.error.iter_mut() {
                        *e = gps_std * normal(rng);
                    }
                }
                let inc = (growth_per_metre * delta).sqrt();
                for e in self.error.iter_mut() {
                    *e += inc * normal(rng);
                }
            }
        }
    }

    /// The estimate of `true_in_world` and the isotropic variance the localiser reports with it.
    pub fn estimate<R: Rng + ?Sized>(
        &mut self,
        true_in_world: &[f64],
        rng: &mut R,
    ) -> (Vec<f64>, f64) {
        let std = match &self.model {
            LocalisationModel::Isotropic { std } => Some(*std),
            LocalisationModel::GpsDenied { gps_std, .. } => self.fixed.then_some(*gps_std),
        };
        if let Some(std) = std {
            for e in self.error.iter_mut() {
                *e = std * normal(rng);
            }
            self.variance = std * std;
        }
        let estimate = true_in_world
            .iter()
            .zip(&self.error)
            .map(|(x, e)| x + e)
            .collect();
        (estimate, self.variance)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use uibo_core::arrival::ArrivalCovariance;

    fn two_zones() -> LocalisationModel {
        LocalisationModel::GpsDenied {
            gps_std: 0.1,
            growth_per_metre: 0.05,
            zones: vec![
                Zone {
                    lower: vec![1.0, -1.0],
                    upper: vec![2.0, 1.0],
                },
                Zone {
                    lower: vec![2.5, -1.0],
                    upper: vec![3.0, 1.0],
                },
            ],
            step: 0.01,
        }
    }

    /// Monte Carlo of the simulator's own localiser: drive `legs` (true = planned path), then
    /// take the estimate; the predicted variance must equal the reported one exactly and the
    /// empirical error variance within 4 standard errors (sample variance of a normal: standard
    /// error `v sqrt(2 / (2 runs))` over both coordinates).
    fn check_against_monte_carlo(legs: &[[f64; 2]], runs: usize, seed: u64) -> f64 {
        let model = two_zones();
        let predictor = GpsDeniedArrival::of(&model, 2).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (last, before) = (legs[legs.len() - 1], &legs[..legs.len() - 1]);
        let mut sum_sq = 0.0;
        let mut predicted = f64::NAN;
        for _ in 0..runs {
            let mut loc = Localiser::new(model.clone(), 2, &legs[0]);
            let mut reported = loc.estimate(&legs[0], &mut rng).1;
            for w in before.windows(2) {
                loc.travel(&w[0], &w[1], &mut rng);
                reported = loc.estimate(&w[1], &mut rng).1;
            }
            let from = before[before.len() - 1];
            // the planner's view: the current estimate's covariance, then the straight path
            let cov = nalgebra::DMatrix::from_diagonal_element(2, 2, reported);
            let arrival = predictor.arrival_covariance(&from, &cov, &last);
            predicted = arrival[(0, 0)];
            assert_eq!(arrival[(0, 1)], 0.0);
            loc.travel(&from, &last, &mut rng);
            let (est, var) = loc.estimate(&last, &mut rng);
            assert!(
                (var - predicted).abs() <= 1e-12 * predicted,
                "{var} vs {predicted}"
            );
            sum_sq += (est[0] - last[0]).powi(2) + (est[1] - last[1]).powi(2);
        }
        let empirical = sum_sq / (2.0 * runs as f64);
        let se = predicted * (2.0 / (2.0 * runs as f64)).sqrt();
        assert!(
            (empirical - predicted).abs() < 4.0 * se,
            "empirical {empirical} vs predicted {predicted} (se {se})"
        );
        predicted
    }

    #[test]
    fn the_gps_denied_arrival_covariance_matches_monte_carlo_of_the_localiser() {
        // The integration rule counts whole steps (a sample on a zone's edge is inside), so the
        // closed forms below hold to one step's growth, 0.05 · 0.01.
        let one_step = 0.05 * 0.01 + 1e-12;
        // Across the first zone and into the second: the walk restarts at the fix and grows
        // over the 0.3 m inside the second zone.
        let v = check_against_monte_carlo(&[[0.0, 0.0], [2.8, 0.0]], 6000, 3);
        assert!((v - (0.01 + 0.05 * 0.3)).abs() <= one_step, "{v}");
        // Starting inside the first zone with a grown variance, ending outside: the GPS floor.
        let v = check_against_monte_carlo(&[[0.0, 0.0], [1.5, 0.0], [2.2, 0.3]], 6000, 4);
        assert!((v - 0.01).abs() < 1e-15, "{v}");
        // Starting inside, staying inside: the walk continues from the current variance.
        let v = check_against_monte_carlo(&[[0.0, 0.0], [1.4, 0.0], [1.9, 0.5]], 6000, 5);
        let inside = 0.01 + 0.05 * 0.4 + 0.05 * (0.5f64.hypot(0.5));
        assert!((v - inside).abs() <= 2.0 * one_step, "{v} vs {inside}");
    }

    #[test]
    fn the_query_covariance_is_the_spread_of_the_recorded_position_around_the_target() {
        // Monte Carlo of the trial's own sequence: the robot aims at the target, arrives at the
        // target plus N(0, σ_exec² I) (the path bent accordingly), and the observation is
        // recorded at the localisation estimate; its spread around the target is Σ_q.
        let model = two_zones();
        // σ_exec² = 0.0064 is well above the tolerance below, so leaving it out would fail.
        let exec = 0.08;
        let predictor = GpsDeniedArrival::of(&model, 2)
            .unwrap()
            .with_execution_std(exec);
        let (from, target) = ([0.5, 0.0], [1.6, 0.2]);
        let zero = nalgebra::DMatrix::zeros(2, 2);
        let q = predictor.query_covariance(&from, &zero, &target);
        let e = predictor.arrival_covariance(&from, &zero, &target);
        assert_eq!(q[(0, 1)], 0.0);
        assert!((q[(0, 0)] - e[(0, 0)] - exec * exec).abs() < 1e-15);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let runs = 6000;
        let mut sum_sq = 0.0;
        for _ in 0..runs {
            let mut loc = Localiser::new(model.clone(), 2, &from);
            let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
            let reached = [target[0] + exec * normal(), target[1] + exec * normal()];
            loc.travel(&from, &reached, &mut rng);
            let (est, _) = loc.estimate(&reached, &mut rng);
            sum_sq += (est[0] - target[0]).powi(2) + (est[1] - target[1]).powi(2);
        }
        let empirical = sum_sq / (2.0 * runs as f64);
        let predicted = q[(0, 0)];
        let se = predicted * (2.0 / (2.0 * runs as f64)).sqrt();
        // The bent path differs from the planned one by the execution error (a few path
        // samples at the zone's edge): a tolerance of 4 standard errors plus one step's growth.
        assert!(
            (empirical - predicted).abs() < 4.0 * se + 0.05 * 0.01 * 2.0,
            "empirical {empirical} vs predicted {predicted} (se {se})"
        );
    }

    #[test]
    fn no_predictor_for_the_isotropic_model() {
        assert!(GpsDeniedArrival::of(&LocalisationModel::Isotropic { std: 0.1 }, 2).is_none());
    }

    #[test]
    fn errors_inside_a_denied_zone_have_the_reported_variance() {
        // Drive 1 unit inside the zone from a fix: variance = gps² + q·1. Over many runs the
        // empirical error variance per coordinate must match it (4000 runs: ±5% at > 3σ).
        let model = LocalisationModel::GpsDenied {
            gps_std: 0.05,
            growth_per_metre: 0.02,
            zones: vec![Zone {
                lower: vec![0.0, -1.0],
                upper: vec![2.0, 1.0],
            }],
            step: 0.01,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut sum_sq = 0.0;
        let runs = 4000;
        let mut reported = 0.0;
        for _ in 0..runs {
            let mut loc = Localiser::new(model.clone(), 2, &[-0.5, 0.0]);
            loc.travel(&[-0.5, 0.0], &[1.0, 0.0], &mut rng);
            let (est, var) = loc.estimate(&[1.0, 0.0], &mut rng);
            reported = var;
            sum_sq += (est[0] - 1.0).powi(2) + est[1].powi(2);
        }
        let expected = 0.05f64.powi(2) + 0.02 * 1.0;
        assert!(
            (reported - expected).abs() < 1e-3,
            "{reported} vs {expected}"
        );
        let empirical = sum_sq / (2.0 * runs as f64);
        assert!(
            (empirical / expected - 1.0).abs() < 0.05,
            "{empirical} vs {expected}"
        );
    }

    #[test]
    fn leaving_the_zone_restores_the_gps_floor() {
        let model = LocalisationModel::GpsDenied {
            gps_std: 0.05,
            growth_per_metre: 0.1,
            zones: vec![Zone {
                lower: vec![0.0, 0.0],
                upper: vec![0.5, 1.0],
            }],
            step: 0.01,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut loc = Localiser::new(model, 2, &[0.1, 0.5]);
        loc.travel(&[0.1, 0.5], &[0.4, 0.5], &mut rng);
        assert!(loc.estimate(&[0.4, 0.5], &mut rng).1 > 0.02);
        loc.travel(&[0.4, 0.5], &[0.9, 0.5], &mut rng);
        assert!((loc.estimate(&[0.9, 0.5], &mut rng).1 - 0.0025).abs() < 1e-15);
    }
}
