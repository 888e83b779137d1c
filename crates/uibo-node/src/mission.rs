//! What the node does with its messages, without I/O: [`Ingest`] turns time-stamped IMU samples
//! and pose estimates into vibration observations and survives what live topics do (silence,
//! reordering, stamp jumps, bad values); [`Mission`] decides when a goal is reached or
//! abandoned and the next one must be planned. Both are driven by message stamps only, never by
//! the wall clock, so a bag and a live robot give the same results.

use uibo_sim::field::{FieldObservation, FieldPipeline, PoseSample};

use crate::config::{MissionSection, PlannerSection, VibrationSection};
use crate::error::Result;

/// Poses older than this (s) behind the latest stamp are forgotten (far more than any
/// reordering window; keeps memory flat over a long mission).
pub const TRACK_HORIZON: f64 = 30.0;

/// Consecutive messages from the future after which the node takes them as a jump forward.
pub const FUTURE_STREAK: u32 = 3;

/// Why a message was skipped. Each is counted under [`Skip::reason`] and logged.
#[derive(Debug, Clone, PartialEq)]
pub enum Skip {
    /// The CDR did not decode (truncated, garbled, or another type on the topic).
    Decode {
        /// The topic.
        topic: String,
        /// The decoder's message (names the field).
        message: String,
    },
    /// A value that must be finite is not.
    NotFinite {
        /// The topic.
        topic: String,
        /// The field.
        field: &'static str,
    },
    /// The pose's x-y covariance is not positive semi-definite.
    NotPsd {
        /// `[c_xx, c_xy, c_yy]`.
        cov: [f64; 3],
    },
    /// The stamp lies more than `vibration.future` after the node's clock.
    Future {
        /// The topic.
        topic: String,
        /// The stamp (s).
        t: f64,
        /// The node's clock (s).
        clock: f64,
    },
}

impl Skip {
    /// The counter this skip is counted under.
    pub fn reason(&self) -> &'static str {
        match self {
            Skip::Decode { .. } => "malformed",
            Skip::NotFinite { .. } => "not-finite",
            Skip::NotPsd { .. } => "covariance-not-psd",
            Skip::Future { .. } => "from-the-future",
        }
    }
}

impl std::fmt::Display for Skip {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Skip::Decode { topic, message } => write!(f, "{topic}: undecodable message: {message}"),
            Skip::NotFinite { topic, field } => write!(f, "{topic}: {field} is not finite"),
            Skip::NotPsd { cov } => write!(
                f,
                "pose covariance [[{}, {}], [{}, {}]] is not positive semi-definite",
                cov[0], cov[1], cov[1], cov[2]
            ),
            Skip::Future { topic, t, clock } => write!(
                f,
                "{topic}: stamp {t:.3} s is {:.3} s ahead of the latest ({clock:.3} s)",
                t - clock
            ),
        }
    }
}

/// A stamp jump that restarted the pipeline (estimates waiting for a pose are dropped; the
/// observations already made stay in the map).
#[derive(Debug, Clone, PartialEq)]
pub struct Reset {
    /// The topic whose stamp jumped.
    pub topic: String,
    /// The clock before (s).
    pub from: f64,
    /// The stamp that moved it (s).
    pub to: f64,
}

impl std::fmt::Display for Reset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let dir = if self.to < self.from {
            "back"
        } else {
            "forward"
        };
        write!(
            f,
            "{}: stamps jumped {dir} from {:.3} s to {:.3} s; the vibration pipeline restarts",
            self.topic, self.from, self.to
        )
    }
}

/// The field pipeline behind checks on every message (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct Ingest {
    settings: VibrationSection,
    pipeline: FieldPipeline,
    clock: f64,
    streak: u32,
    resets: u64,
}

impl Ingest {
    /// An empty pipeline.
    pub fn new(settings: VibrationSection) -> Result<Self> {
        let pipeline = FieldPipeline::new(settings.settings(), settings.reorder_window)?;
        Ok(Ingest {
            settings,
            pipeline,
            clock: f64::NEG_INFINITY,
            streak: 0,
            resets: 0,
        })
    }

    /// The latest accepted stamp (`-∞` before the first message).
    pub fn clock(&self) -> f64 {
        self.clock
    }

    /// Stamp jumps so far.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Estimates that found no pose to pair with.
    pub fn unpaired(&self) -> u64 {
        self.pipeline.unpaired()
    }

    fn stamp(&mut self, topic: &str, t: f64) -> std::result::Result<Option<Reset>, Skip> {
        if !t.is_finite() {
            return Err(Skip::NotFinite {
                topic: topic.into(),
                field: "header.stamp",
            });
        }
        if self.clock == f64::NEG_INFINITY {
            self.clock = t;
            return Ok(None);
        }
        let mut reset = None;
        if t > self.clock + self.settings.future {
            self.streak += 1;
            if self.streak < FUTURE_STREAK {
                return Err(Skip::Future {
                    topic: topic.into(),
                    t,
                    clock: self.clock,
                });
            }
            reset = Some(self.restart(topic, t));
        } else if t < self.clock - self.settings.jump_back {
            reset = Some(self.restart(topic, t));
        }
        self.streak = 0;
        self.clock = self.clock.max(t);
        Ok(reset)
    }

    fn restart(&mut self, topic: &str, t: f64) -> Reset {
        let reset = Reset {
            topic: topic.into(),
            from: self.clock,
            to: t,
        };
        // The settings were checked when the first pipeline was made.
        if let Ok(p) = FieldPipeline::new(self.settings.settings(), self.settings.reorder_window) {
            self.pipeline = p;
        }
        self.clock = t;
        self.resets += 1;
        reset
    }

    /// Ends the stream (the node is stopping): pairs every estimate still waiting against the
    /// poses so far, as `uibo replay` does at the end of a bag. Returns those observations and
    /// the unpaired count.
    pub fn finish(self) -> (Vec<FieldObservation>, u64) {
        let (out, _, unpaired) = self.pipeline.finish();
        (out, unpaired)
    }

    /// One IMU sample (vertical acceleration `accel_z` at `t`). Returns the reset it caused.
    pub fn imu(
        &mut self,
        topic: &str,
        t: f64,
        accel_z: f64,
    ) -> std::result::Result<Option<Reset>, Skip> {
        if !accel_z.is_finite() {
            return Err(Skip::NotFinite {
                topic: topic.into(),
                field: "linear_acceleration.z",
            });
        }
        let reset = self.stamp(topic, t)?;
        self.pipeline.push_imu(t, accel_z);
        Ok(reset)
    }

    /// One pose estimate with the speed it reports (odometry twist). Returns the observations
    /// it completes and the reset it caused.
    pub fn pose(
        &mut self,
        topic: &str,
        sample: PoseSample,
        twist: Option<f64>,
    ) -> std::result::Result<(Vec<FieldObservation>, Option<Reset>), Skip> {
        let finite = |v: f64, field| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Skip::NotFinite {
                    topic: topic.into(),
                    field,
                })
            }
        };
        finite(sample.x, "pose.pose.position.x")?;
        finite(sample.y, "pose.pose.position.y")?;
        for c in sample.cov {
            finite(c, "pose.covariance")?;
        }
        let [a, b, c] = sample.cov;
        if a < 0.0 || c < 0.0 || a * c - b * b < -1e-12 * (a * c).abs().max(1e-300) {
            return Err(Skip::NotPsd { cov: sample.cov });
        }
        let reset = self.stamp(topic, sample.t)?;
        let out = self
            .pipeline
            .push_pose(sample, twist.filter(|s| s.is_finite()));
        self.pipeline
            .forget_before(self.pipeline.latest() - TRACK_HORIZON);
        Ok((out, reset))
    }
}

/// A goal the node sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// 1, 2, … in sending order.
    pub id: u64,
    /// Where (map frame).
    pub target: [f64; 2],
    /// The message time it was sent at (s).
    pub sent_at: f64,
}

/// How a goal ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The pose estimate came within the tolerance.
    Reached,
    /// Not reached within the timeout.
    TimedOut,
    /// Navigation reported failure (rejected, aborted, canceled, no answer).
    Failed,
}

/// Why a goal is to be planned now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlanReason {
    /// The first pose arrived and there is no goal yet.
    Start,
    /// The previous goal ended so.
    After(Goal, Outcome),
}

/// A request for the next goal from the pose `from`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanRequest {
    /// The pose estimate the goal is planned from.
    pub from: PoseSample,
    /// Why.
    pub reason: PlanReason,
}

/// The goal bookkeeping (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct Mission {
    settings: MissionSection,
    current: Option<Goal>,
    waiting: bool,
    paused: bool,
    sent: u64,
    outcomes: Vec<(Goal, Outcome)>,
}

impl Mission {
    /// No goal yet.
    pub fn new(settings: MissionSection) -> Self {
        Mission {
            settings,
            current: None,
            waiting: false,
            paused: false,
            sent: 0,
            outcomes: Vec::new(),
        }
    }

    /// The goal being driven to.
    pub fn current(&self) -> Option<Goal> {
        self.current
    }

    /// Every goal that ended, with how.
    pub fn outcomes(&self) -> &[(Goal, Outcome)] {
        &self.outcomes
    }

    /// Goals sent.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Whether a plan was requested and not yet answered.
    pub fn waiting(&self) -> bool {
        self.waiting
    }

    /// Whether goals are paused.
    pub fn paused(&self) -> bool {
        self.paused
    }

    /// Pauses (no new plan requests; the current goal stays) or resumes.
    pub fn set_paused(&mut self, paused: bool) {
        self.paused = paused;
    }

    /// Whether `max_goals` goals were sent.
    pub fn finished(&self) -> bool {
        self.settings.max_goals > 0 && self.sent >= self.settings.max_goals as u64
    }

    /// The pose `p` arrived: ends the current goal if it is reached or timed out, and asks
    /// for the next one when there is none (unless paused, finished or already asked).
    pub fn on_pose(&mut self, p: &PoseSample) -> Option<PlanRequest> {
        let mut reason = None;
        if let Some(goal) = self.current {
            let d = (p.x - goal.target[0]).hypot(p.y - goal.target[1]);
            let outcome = if d <= self.settings.goal_tolerance {
                Some(Outcome::Reached)
            } else if p.t - goal.sent_at > self.settings.goal_timeout {
                Some(Outcome::TimedOut)
            } else {
                None
            };
            if let Some(o) = outcome {
                self.outcomes.push((goal, o));
                self.current = None;
                reason = Some(PlanReason::After(goal, o));
            }
        } else if self.sent == 0 {
            reason = Some(PlanReason::Start);
        }
        if self.current.is_some() || self.waiting || self.paused || self.finished() {
            return None;
        }
        let reason = reason.unwrap_or(PlanReason::Start);
        self.waiting = true;
        Some(PlanRequest { from: *p, reason })
    }

    /// Navigation ended the current goal with `outcome` (its result arrived); the next goal is
    /// planned from `p`, the latest pose. `None` without a current goal, or when no plan is to
    /// be asked (paused, finished, already asked).
    pub fn end_current(&mut self, outcome: Outcome, p: Option<&PoseSample>) -> Option<PlanRequest> {
        let goal = self.current.take()?;
        self.outcomes.push((goal, outcome));
        let p = p?;
        if self.waiting || self.paused || self.finished() {
            return None;
        }
        self.waiting = true;
        Some(PlanRequest {
            from: *p,
            reason: PlanReason::After(goal, outcome),
        })
    }

    /// The planned goal is being sent at message time `t`.
    pub fn sent_goal(&mut self, target: [f64; 2], t: f64) -> Goal {
        self.sent += 1;
        self.waiting = false;
        let goal = Goal {
            id: self.sent,
            target,
            sent_at: t,
        };
        self.current = Some(goal);
        goal
    }

    /// The plan failed: the next pose asks again.
    pub fn plan_failed(&mut self) {
        self.waiting = false;
    }
}

/// The first goal: `mission.first_goal`, or the centre of the box.
pub fn first_goal(mission: &MissionSection, planner: &PlannerSection) -> [f64; 2] {
    mission.first_goal.unwrap_or_else(|| {
        let b = planner.bounds;
        [0.5 * (b[0][0] + b[0][1]), 0.5 * (b[1][0] + b[1][1])]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(t: f64, x: f64, y: f64) -> PoseSample {
        PoseSample {
            t,
            x,
            y,
            cov: [0.01, 0.0, 0.01],
        }
    }

    fn ingest() -> Ingest {
        Ingest::new(VibrationSection {
            window: 10,
            rate_hz: 5.0,
            min_speed: 0.1,
            max_speed: 2.0,
            reorder_window: 0.2,
            ..VibrationSection::default()
        })
        .unwrap()
    }

    /// Driving at 0.5 m/s with IMU at 200 Hz gives estimates at 5 Hz, paired with the pose.
    #[test]
    fn a_steady_drive_makes_observations_at_the_posting_rate() {
        let mut ing = ingest();
        let mut obs = Vec::new();
        for k in 0..2000 {
            let t = 0.005 * k as f64;
            ing.imu("/imu", t, 9.80665 + if k % 2 == 0 { 0.3 } else { -0.3 })
                .unwrap();
            if k % 20 == 0 {
                let (o, r) = ing.pose("/pose", pose(t, 0.5 * t, 1.0), None).unwrap();
                assert_eq!(r, None);
                obs.extend(o);
            }
        }
        // 10 s at 5 Hz, less the first window and the last reorder window
        assert!((45..=50).contains(&obs.len()), "{}", obs.len());
        for o in &obs {
            assert!((o.vibration - 0.3).abs() < 1e-9, "RMS of ±0.3 is 0.3");
            assert!((o.pose.x - 0.5 * o.t).abs() < 1e-9);
        }
    }

    #[test]
    fn bad_values_are_skipped_with_a_reason() {
        let mut ing = ingest();
        let e = ing.imu("/imu", 1.0, f64::NAN).unwrap_err();
        assert_eq!(e.reason(), "not-finite");
        assert!(e.to_string().contains("linear_acceleration.z"), "{e}");
        let e = ing.imu("/imu", f64::INFINITY, 9.8).unwrap_err();
        assert!(e.to_string().contains("header.stamp"), "{e}");
        let mut p = pose(1.0, 0.0, 0.0);
        p.cov = [0.01, f64::NAN, 0.01];
        assert_eq!(ing.pose("/p", p, None).unwrap_err().reason(), "not-finite");
        p.cov = [0.01, 0.02, 0.01];
        let e = ing.pose("/p", p, None).unwrap_err();
        assert_eq!(e.reason(), "covariance-not-psd");
        assert!(e.to_string().contains("0.02"), "{e}");
        p.cov = [-0.01, 0.0, 0.01];
        assert_eq!(
            ing.pose("/p", p, None).unwrap_err().reason(),
            "covariance-not-psd"
        );
        assert_eq!(ing.clock(), f64::NEG_INFINITY, "nothing accepted");
    }

    #[test]
    fn a_stamp_from_the_future_is_skipped_until_it_persists() {
        let mut ing = ingest();
        ing.imu("/imu", 10.0, 9.8).unwrap();
        let e = ing.pose("/p", pose(100.0, 0.0, 0.0), None).unwrap_err();
        assert_eq!(e.reason(), "from-the-future");
        assert_eq!(ing.clock(), 10.0);
        // the clock moves on normally, the streak is broken
        ing.imu("/imu", 10.1, 9.8).unwrap();
        assert!(ing.pose("/p", pose(100.0, 0.0, 0.0), None).is_err());
        assert!(ing.imu("/imu", 200.0, 9.8).is_err());
        // the third in a row is a jump forward
        let r = ing.imu("/imu", 200.1, 9.8).unwrap().expect("a reset");
        assert_eq!((r.from, r.to), (10.1, 200.1));
        assert!(r.to_string().contains("forward"), "{r}");
        assert_eq!(ing.resets(), 1);
    }

    #[test]
    fn a_jump_back_resets_and_the_pipeline_starts_again() {
        let mut ing = ingest();
        let mut before = 0;
        for k in 0..1000 {
            let t = 100.0 + 0.005 * k as f64;
            ing.imu("/imu", t, 9.80665 + 0.2).unwrap();
            if k % 20 == 0 {
                before += ing.pose("/p", pose(t, 0.5 * t, 0.0), None).unwrap().0.len();
            }
        }
        assert!(before > 0);
        let r = ing.imu("/imu", 1.0, 9.8).unwrap().expect("a reset");
        assert!(r.to_string().contains("back"), "{r}");
        assert_eq!(ing.clock(), 1.0);
        // after the reset the pipeline works from the new time on
        let mut after = 0;
        for k in 1..1000 {
            let t = 1.0 + 0.005 * k as f64;
            ing.imu("/imu", t, 9.80665 + 0.2).unwrap();
            if k % 20 == 0 {
                let (o, r) = ing.pose("/p", pose(t, 0.5 * t, 0.0), None).unwrap();
                assert_eq!(r, None);
                assert!(o.iter().all(|o| o.t < 10.0));
                after += o.len();
            }
        }
        assert!(after > 0);
    }

    #[test]
    fn goals_end_when_reached_or_timed_out() {
        let settings = MissionSection {
            goal_tolerance: 0.5,
            goal_timeout: 10.0,
            first_goal: None,
            max_goals: 3,
            start_paused: false,
            min_goal_distance: 1.0,
        };
        let mut m = Mission::new(settings);
        let req = m.on_pose(&pose(0.0, 0.0, 0.0)).expect("start");
        assert_eq!(req.reason, PlanReason::Start);
        assert!(m.on_pose(&pose(0.1, 0.0, 0.0)).is_none(), "already asked");
        let g = m.sent_goal([5.0, 0.0], 0.2);
        assert_eq!(g.id, 1);
        assert!(m.on_pose(&pose(1.0, 4.0, 0.0)).is_none(), "1 m away");
        let req = m.on_pose(&pose(2.0, 4.6, 0.0)).expect("reached");
        assert_eq!(req.reason, PlanReason::After(g, Outcome::Reached));
        let g2 = m.sent_goal([0.0, 5.0], 2.0);
        assert!(m.on_pose(&pose(11.9, 4.0, 0.0)).is_none());
        let req = m.on_pose(&pose(12.1, 4.0, 0.0)).expect("timed out");
        assert_eq!(req.reason, PlanReason::After(g2, Outcome::TimedOut));
        m.set_paused(true);
        m.plan_failed();
        assert!(m.on_pose(&pose(12.2, 4.0, 0.0)).is_none(), "paused");
        m.set_paused(false);
        assert!(m.on_pose(&pose(12.3, 4.0, 0.0)).is_some());
        m.sent_goal([1.0, 1.0], 12.3);
        assert!(
            m.on_pose(&pose(13.0, 1.0, 1.0)).is_none(),
            "three sent: finished"
        );
        assert!(m.finished());
        assert_eq!(m.outcomes().len(), 3);
    }
}
