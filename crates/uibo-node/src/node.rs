//! The live node: topics in, [`Ingest`] and [`Mission`] on the control loop, the [`Brain`] on its
//! own thread, goals, maps and state out (docs/node.md).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::time::{Duration, Instant};

use ros2_client::rosout::RosoutRaw;
use ros2_client::{NodeName, NodeOptions};
use rustdds::mio1::{Events, Interest, Poll, Token};
use serde::Serialize;
use uibo_io::ros2::cdr::{
    self, Endianness, Header, MapMetaData, OccupancyGrid, Pose, PoseStamped, Quaternion, Time,
    Vector3,
};
use uibo_sim::field::PoseSample;

use crate::brain::{Brain, Choice, MapSnapshot, Reply, Request, occupancy};
use crate::config::{GoalMode, NodeConfig, PoseKind};
use crate::dds::{self, Endpoints, RawCdr, RawReader, RawWriter};
use crate::error::{NodeError, Result};
use crate::mission::{Ingest, Mission, Outcome, Reset, Skip};
use crate::nav::{NavEvent, Navigator};

/// How many messages of one skip reason are logged one by one before the node logs only every
/// hundredth (the counters count them all).
pub const LOG_FIRST: u64 = 10;

/// What the node counted (published as JSON on the state topic, returned at the end).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Counters {
    /// IMU messages accepted.
    pub imu: u64,
    /// Pose messages accepted.
    pub poses: u64,
    /// Observations made.
    pub observations: u64,
    /// Observations the GP refused.
    pub refused: u64,
    /// Estimates that found no pose to pair with.
    pub unpaired: u64,
    /// Messages skipped, by reason.
    pub skipped: BTreeMap<String, u64>,
    /// Stamp jumps (pipeline restarts).
    pub resets: u64,
    /// Goals sent.
    pub goals_sent: u64,
    /// Goals reached.
    pub goals_reached: u64,
    /// Goals abandoned after the timeout.
    pub goals_timed_out: u64,
    /// Goals navigation reported failed (rejected, aborted, canceled, no answer); their
    /// surroundings are excluded from later goals.
    pub goals_failed: u64,
    /// NavigateToPose feedback messages read.
    pub feedback: u64,
    /// Goals sent with `planner.safety` although no candidate path was safe (the least risky).
    pub goals_unsafe: u64,
    /// Plans that failed.
    pub plans_failed: u64,
    /// Maps published.
    pub maps: u64,
    /// Wall time from the pose that ended a goal to the next goal's publication (ms): last.
    pub goal_latency_ms: f64,
    /// … and the largest.
    pub goal_latency_ms_max: f64,
    /// The most IMU messages taken from the reader in one pass (a backlog indicator: with
    /// the node keeping up it stays near the number arriving between two passes).
    pub imu_batch_max: u64,
    /// Hyperparameter relearns taken into use.
    pub relearns: u64,
    /// Observations read from `--resume`'s session.
    pub resumed: u64,
}

/// How to run the node.
#[derive(Debug, Clone)]
pub struct NodeRun {
    /// The configuration.
    pub config: NodeConfig,
    /// Where the session is written when the node stops (`session.out` unless overridden).
    pub out: std::path::PathBuf,
    /// A session folder to start from: its `observations.csv` is given to the GP first.
    pub resume: Option<std::path::PathBuf>,
}

impl NodeRun {
    /// `config` writing to its `session.out`, not resuming.
    pub fn new(config: NodeConfig) -> Self {
        NodeRun {
            out: config.session.out.clone(),
            config,
            resume: None,
        }
    }
}

/// The state topic's JSON.
#[derive(Debug, Clone, Serialize)]
struct State<'a> {
    node: &'a str,
    /// The message time of the latest accepted stamp (s).
    clock: f64,
    paused: bool,
    finished: bool,
    goal: Option<[f64; 2]>,
    goal_id: Option<u64>,
    gp_observations: usize,
    /// NavigateToPose's last feedback (m).
    distance_remaining: Option<f32>,
    map_frame: &'a str,
    mean_range: [f64; 2],
    std_range: [f64; 2],
    counters: &'a Counters,
}

/// The node's topics.
struct Io {
    imu: RawReader,
    pose: RawReader,
    control: RawReader,
    goal: RawWriter,
    map_mean: RawWriter,
    map_std: RawWriter,
    state: RawWriter,
    observations: RawWriter,
    diagnostics: RawWriter,
    /// The speed mask and its `CostmapFilterInfo`, when `costmap_filter.enabled`.
    filter: Option<(RawWriter, RawWriter)>,
}

const IMU: Token = Token(1);
const POSE: Token = Token(2);
const CONTROL: Token = Token(3);
const BRAIN: Token = Token(4);

/// The state is also published this often (wall time), whatever the messages do, so that a
/// monitor sees the counters move (the maps and the pipeline go by message time only).
const STATE_HEARTBEAT: Duration = Duration::from_secs(1);

/// How often (wall time) the node looks in discovery for writers of another type on its
/// topics.
const GRAPH_CHECK: Duration = Duration::from_millis(500);

/// The header stamp (s) every message the node reads starts with; `-∞` if there is none (the
/// message is then decoded first, and counted as malformed).
fn header_stamp(raw: &RawCdr) -> f64 {
    let Ok(mut r) = cdr::CdrReader::new(&raw.0) else {
        return f64::NEG_INFINITY;
    };
    match (r.i32("header.stamp.sec"), r.u32("header.stamp.nanosec")) {
        (Ok(sec), Ok(nanosec)) => Time { sec, nanosec }.seconds(),
        _ => f64::NEG_INFINITY,
    }
}

fn stamp_of(t: f64) -> Time {
    Time::from_nanoseconds((t.max(0.0) * 1e9).round() as u64)
}

fn write(writer: &RawWriter, message: Vec<u8>, what: &str) -> Result<()> {
    writer
        .write(RawCdr(message), None)
        .map_err(|e| NodeError::Dds {
            context: format!("publishing {what}"),
            message: e.to_string(),
        })
}

/// The running node.
struct Live {
    config: NodeConfig,
    io: Io,
    ros: ros2_client::Node,
    ingest: Ingest,
    mission: Mission,
    brain: Sender<Request>,
    counters: Counters,
    last_map: f64,
    last_pose: Option<PoseSample>,
    /// Every goal sent, for the session's `goals.csv` (outcomes filled in when it is written).
    goal_log: Vec<uibo_io::session::GoalRow>,
    gp_observations: usize,
    /// The pose estimates every `session.path_spacing` metres, for the session's `/path`.
    path: Vec<PoseSample>,
    /// Every observation as FLOAT32 `x, y, 0, vibration` (the observations topic).
    observed: Vec<f32>,
    /// Wall time of the last IMU message (for the diagnostics only).
    last_imu_wall: Option<Instant>,
    /// Skips counted at the last diagnostics.
    skipped_at_diagnostics: u64,
    /// The NavigateToPose client, with `navigation.mode = "action"`.
    nav: Option<crate::nav::Navigator>,
    /// The last feedback's distance remaining (m).
    distance_remaining: Option<f32>,
}

impl Live {
    fn log(&self, level: ros2_client::log::LogLevel, message: &str) {
        let t = self.ingest.clock();
        let stamp = if t.is_finite() {
            ros2_client::builtin_interfaces::Time::from_nanos((t.max(0.0) * 1e9) as i64)
        } else {
            ros2_client::builtin_interfaces::Time::ZERO
        };
        self.ros.rosout_raw(
            stamp,
            level,
            &self.config.ros.node_name,
            message,
            file!(),
            "uibo_node",
            line!(),
        );
        eprintln!("[uibo-node] {message}");
    }

    fn skip(&mut self, skip: &Skip) {
        let n = self
            .counters
            .skipped
            .entry(skip.reason().to_string())
            .or_insert(0);
        *n += 1;
        let n = *n;
        if n <= LOG_FIRST || n.is_multiple_of(100) {
            let message = format!("skipped ({} #{n}): {skip}", skip.reason());
            self.log(ros2_client::log::LogLevel::Warn, &message);
        }
    }

    fn reset(&mut self, reset: &Reset) {
        self.counters.resets += 1;
        self.log(ros2_client::log::LogLevel::Warn, &reset.to_string());
    }

    fn on_imu(&mut self, raw: &RawCdr) {
        let topic = self.config.topics.imu.name.clone();
        let m = match cdr::decode_imu(&raw.0) {
            Ok(m) => m,
            Err(e) => {
                return self.skip(&Skip::Decode {
                    topic,
                    message: e.to_string(),
                });
            }
        };
        match self
            .ingest
            .imu(&topic, m.header.stamp.seconds(), m.linear_acceleration.z)
        {
            Ok(reset) => {
                self.counters.imu += 1;
                self.last_imu_wall = Some(Instant::now());
                if let Some(r) = reset {
                    self.reset(&r);
                }
            }
            Err(s) => self.skip(&s),
        }
    }

    fn on_pose(&mut self, raw: &RawCdr) {
        let topic = self.config.topics.pose.name.clone();
        let decoded = match self.config.topics.pose_type {
            PoseKind::PoseWithCovariance => {
                cdr::decode_pose_with_covariance_stamped(&raw.0).map(|m| (m.header, m.pose, None))
            }
            PoseKind::Odometry => cdr::decode_odometry(&raw.0).map(|m| {
                (
                    m.header.clone(),
                    m.pose,
                    Some(uibo_io::replay::odometry_speed(&m)),
                )
            }),
        };
        let (header, pose, twist) = match decoded {
            Ok(d) => d,
            Err(e) => {
                return self.skip(&Skip::Decode {
                    topic,
                    message: e.to_string(),
                });
            }
        };
        // The pairing `uibo replay` does on bags, bit for bit.
        let sample = uibo_io::replay::pose_sample(header.stamp.seconds(), &pose);
        match self.ingest.pose(&topic, sample, twist) {
            Ok((observations, reset)) => {
                self.counters.poses += 1;
                if let Some(r) = reset {
                    self.reset(&r);
                }
                if !observations.is_empty() {
                    self.counters.observations += observations.len() as u64;
                    for o in &observations {
                        let p = [o.pose.x, o.pose.y, 0.0, o.vibration];
                        self.observed.extend(p.map(|v| v as f32));
                    }
                    let _ = self.brain.send(Request::Observe(observations));
                }
                self.last_pose = Some(sample);
                let far = self.path.last().is_none_or(|p| {
                    (p.x - sample.x).hypot(p.y - sample.y) >= self.config.session.path_spacing
                });
                if far && self.path.last().is_none_or(|p| p.t < sample.t) {
                    self.path.push(sample);
                }
                self.after_pose(&sample);
            }
            Err(s) => self.skip(&s),
        }
        self.counters.unpaired = self.ingest.unpaired();
    }

    /// The goal log with each goal's outcome (`open` if it has none yet).
    fn goal_rows(&self) -> Vec<uibo_io::session::GoalRow> {
        let ended: BTreeMap<u64, Outcome> = self
            .mission
            .outcomes()
            .iter()
            .map(|(g, o)| (g.id, *o))
            .collect();
        let mut rows = self.goal_log.clone();
        for row in &mut rows {
            row.outcome = match ended.get(&row.goal) {
                Some(Outcome::Reached) => "reached",
                Some(Outcome::TimedOut) => "timed_out",
                Some(Outcome::Failed) => "failed",
                None => "open",
            }
            .into();
        }
        rows
    }

    fn after_pose(&mut self, sample: &PoseSample) {
        let before = self.mission.outcomes().len();
        let request = self.mission.on_pose(sample);
        let ended: Vec<_> = self
            .mission
            .outcomes()
            .iter()
            .skip(before)
            .copied()
            .collect();
        for (goal, outcome) in ended {
            match outcome {
                Outcome::Reached => self.counters.goals_reached += 1,
                Outcome::Failed => self.counters.goals_failed += 1,
                Outcome::TimedOut => {
                    self.counters.goals_timed_out += 1;
                    self.log(
                        ros2_client::log::LogLevel::Warn,
                        &format!(
                            "goal {} at ({:.2}, {:.2}) not reached in {} s: abandoned",
                            goal.id,
                            goal.target[0],
                            goal.target[1],
                            self.config.mission.goal_timeout
                        ),
                    );
                }
            }
        }
        if let Some(r) = request {
            let _ = self.brain.send(Request::Plan(r, Instant::now()));
        }
        if sample.t - self.last_map >= self.config.map.period || self.last_map.is_infinite() {
            self.last_map = sample.t;
            let _ = self.brain.send(Request::Map(sample.t));
        }
    }

    /// What the NavigateToPose action reported since the last pass.
    fn on_navigation(&mut self) {
        let Some(nav) = &mut self.nav else {
            return;
        };
        for event in nav.poll() {
            if self.mission.current().is_none() {
                // The goal already ended (tolerance or timeout) while its result was on the
                // way: the next goal will preempt it.
                continue;
            }
            let outcome = match event {
                NavEvent::Accepted => continue,
                NavEvent::Feedback(d) => {
                    self.counters.feedback += 1;
                    self.distance_remaining = Some(d);
                    continue;
                }
                NavEvent::Succeeded => Outcome::Reached,
                NavEvent::Failed(why) => {
                    if let Some(goal) = self.mission.current() {
                        let _ = self.brain.send(Request::Exclude(goal.target));
                        let message = format!(
                            "goal {} at ({:.2}, {:.2}) failed: {why}; its surroundings ({} m) are excluded",
                            goal.id,
                            goal.target[0],
                            goal.target[1],
                            self.config.navigation.exclusion_radius
                        );
                        self.log(ros2_client::log::LogLevel::Warn, &message);
                    }
                    Outcome::Failed
                }
            };
            match outcome {
                Outcome::Reached => self.counters.goals_reached += 1,
                _ => self.counters.goals_failed += 1,
            }
            if let Some(r) = self.mission.end_current(outcome, self.last_pose.as_ref()) {
                let _ = self.brain.send(Request::Plan(r, Instant::now()));
            }
        }
    }

    fn on_control(&mut self, raw: &RawCdr) -> bool {
        let topic = self.config.topics.control.name.clone();
        let command = match cdr::decode_string(&raw.0) {
            Ok(c) => c,
            Err(e) => {
                self.skip(&Skip::Decode {
                    topic,
                    message: e.to_string(),
                });
                return false;
            }
        };
        match command.trim() {
            "pause" => self.mission.set_paused(true),
            "start" | "resume" => {
                self.mission.set_paused(false);
                if let Some(p) = self.last_pose {
                    self.after_pose(&p);
                }
            }
            "shutdown" => return true,
            other => {
                self.counters
                    .skipped
                    .entry("unknown-command".into())
                    .and_modify(|n| *n += 1)
                    .or_insert(1);
                self.log(
                    ros2_client::log::LogLevel::Warn,
                    &format!("{topic}: unknown command {other:?} (start, pause, resume, shutdown)"),
                );
                return false;
            }
        }
        self.log(
            ros2_client::log::LogLevel::Info,
            &format!("command {:?}", command.trim()),
        );
        self.publish_state();
        false
    }

    fn on_reply(&mut self, reply: Reply) -> Result<()> {
        match reply {
            Reply::Planned {
                request,
                target,
                choice,
                safety,
                timing,
            } => {
                // Stamped with the pose it was planned from; its timeout counts from the
                // node's clock now.
                let from = request.from;
                let goal = self
                    .mission
                    .sent_goal(target, self.ingest.clock().max(from.t));
                let t = from.t;
                let yaw = (target[1] - from.y).atan2(target[0] - from.x);
                let message = PoseStamped {
                    header: Header {
                        stamp: stamp_of(t),
                        frame_id: self.config.frames.map.clone(),
                    },
                    pose: Pose {
                        position: Vector3 {
                            x: target[0],
                            y: target[1],
                            z: 0.0,
                        },
                        orientation: Quaternion {
                            x: 0.0,
                            y: 0.0,
                            z: (0.5 * yaw).sin(),
                            w: (0.5 * yaw).cos(),
                        },
                    },
                };
                match &mut self.nav {
                    Some(nav) => nav.send(crate::nav::PoseStamped {
                        header: crate::nav::Header {
                            stamp: crate::nav::Stamp {
                                sec: message.header.stamp.sec,
                                nanosec: message.header.stamp.nanosec,
                            },
                            frame_id: message.header.frame_id.clone(),
                        },
                        pose: crate::nav::Pose {
                            position: [target[0], target[1], 0.0],
                            orientation: [
                                0.0,
                                0.0,
                                message.pose.orientation.z,
                                message.pose.orientation.w,
                            ],
                        },
                    })?,
                    None => write(
                        &self.io.goal,
                        cdr::encode_pose_stamped(&message, Endianness::Little),
                        "the goal",
                    )?,
                }
                self.counters.goals_sent += 1;
                let ms = timing.asked.elapsed().as_secs_f64() * 1e3;
                self.counters.goal_latency_ms = ms;
                self.counters.goal_latency_ms_max = self.counters.goal_latency_ms_max.max(ms);
                let (how, name) = match choice {
                    Choice::First => ("first goal", "first"),
                    Choice::Acquisition => ("acquisition maximiser", "acquisition"),
                    Choice::MostUncertain => ("most uncertain cell", "most_uncertain"),
                    Choice::OutsideExclusions => {
                        ("best cell outside failed goals", "outside_exclusions")
                    }
                };
                self.goal_log.push(uibo_io::session::GoalRow {
                    goal: goal.id,
                    t,
                    x: target[0],
                    y: target[1],
                    choice: name.into(),
                    observations: timing.observations,
                    latency_ms: ms,
                    queued_ms: timing.queued.as_secs_f64() * 1e3,
                    planning_ms: timing.planning.as_secs_f64() * 1e3,
                    path_risk: safety.map(|(risk, _)| risk),
                    outcome: "open".into(),
                });
                let risk = match safety {
                    Some((risk, true)) => format!(", path risk {risk:.3}"),
                    Some((risk, false)) => {
                        self.counters.goals_unsafe += 1;
                        format!(", no safe path: the least risky, {risk:.3}")
                    }
                    None => String::new(),
                };
                self.log(
                    if matches!(safety, Some((_, false))) {
                        ros2_client::log::LogLevel::Warn
                    } else {
                        ros2_client::log::LogLevel::Info
                    },
                    &format!(
                        "goal {} ({how}) at ({:.2}, {:.2}){risk}; planned in {:.1} ms on {} observations, sent {:.1} ms after the arrival",
                        goal.id,
                        target[0],
                        target[1],
                        timing.planning.as_secs_f64() * 1e3,
                        timing.observations,
                        ms
                    ),
                );
                self.publish_state();
            }
            Reply::PlanFailed(message) => {
                self.counters.plans_failed += 1;
                self.mission.plan_failed();
                self.log(
                    ros2_client::log::LogLevel::Error,
                    &format!("planning failed: {message}"),
                );
            }
            Reply::Refused { count, message } => {
                self.counters.refused += count as u64;
                self.log(
                    ros2_client::log::LogLevel::Warn,
                    &format!("the GP refused {count} observation(s): {message}"),
                );
            }
            Reply::Relearnt {
                observations,
                params,
            } => {
                self.counters.relearns += 1;
                self.log(
                    ros2_client::log::LogLevel::Info,
                    &format!("hyperparameters relearnt on {observations} observations: {params}"),
                );
            }
            Reply::RelearnFailed(message) => self.log(
                ros2_client::log::LogLevel::Warn,
                &format!("relearning failed, the hyperparameters stay: {message}"),
            ),
            Reply::Map(m) => {
                self.gp_observations = m.observations;
                self.publish_map(&m)?;
                self.counters.maps += 1;
                self.publish_state();
            }
        }
        Ok(())
    }

    fn grid(&self, m: &MapSnapshot, values: &[f64], range: [f64; 2]) -> OccupancyGrid {
        let b = self.config.planner.bounds;
        OccupancyGrid {
            header: Header {
                stamp: stamp_of(m.t),
                frame_id: self.config.frames.map.clone(),
            },
            info: MapMetaData {
                map_load_time: stamp_of(m.t),
                resolution: self.config.map.resolution as f32,
                width: m.shape.0 as u32,
                height: m.shape.1 as u32,
                origin: Pose {
                    position: Vector3 {
                        x: b[0][0],
                        y: b[1][0],
                        z: 0.0,
                    },
                    orientation: Quaternion::default(),
                },
            },
            data: values.iter().map(|&v| occupancy(v, range)).collect(),
        }
    }

    fn publish_map(&mut self, m: &MapSnapshot) -> Result<()> {
        let mean = self.grid(m, &m.mean, self.config.map.mean_range);
        let std = self.grid(m, &m.std, self.config.map.std_range);
        if let Some((mask_writer, _)) = &self.io.filter {
            let f = &self.config.costmap_filter;
            let mut mask = mean.clone();
            mask.data = m.mean.iter().map(|&r| f.mask_value(r)).collect();
            write(
                mask_writer,
                cdr::encode_occupancy_grid(&mask, Endianness::Little),
                "the speed mask",
            )?;
        }
        let header = Header {
            stamp: stamp_of(m.t),
            frame_id: self.config.frames.map.clone(),
        };
        write(
            &self.io.observations,
            cdr::encode_float_cloud(
                &header,
                &["x", "y", "z", "vibration"],
                &self.observed,
                Endianness::Little,
            ),
            "the observations",
        )?;
        self.publish_diagnostics(&header)?;
        write(
            &self.io.map_mean,
            cdr::encode_occupancy_grid(&mean, Endianness::Little),
            "the mean map",
        )?;
        write(
            &self.io.map_std,
            cdr::encode_occupancy_grid(&std, Endianness::Little),
            "the std map",
        )
    }

    /// Writers discovered on the node's subscribed topics with another type than the node
    /// reads: DDS does not deliver their samples, so each is counted (`wrong-type`) and logged
    /// once.
    fn check_writers(&mut self, ep: &Endpoints, seen: &mut std::collections::BTreeSet<String>) {
        let t = &self.config.topics;
        let expected = [
            (
                dds::dds_topic_name(&t.imu.name),
                dds::dds_type_name("sensor_msgs/msg/Imu"),
            ),
            (
                dds::dds_topic_name(&t.pose.name),
                dds::dds_type_name(t.pose_type.ros_type()),
            ),
            (
                dds::dds_topic_name(&t.control.name),
                dds::dds_type_name("std_msgs/msg/String"),
            ),
        ];
        for w in ep.participant().discovered_writers() {
            let p = &w.publication_topic_data;
            let Some((topic, want)) = expected.iter().find(|(name, _)| *name == p.topic_name)
            else {
                continue;
            };
            if p.type_name == *want || !seen.insert(format!("{:?}", p.key)) {
                continue;
            }
            self.counters
                .skipped
                .entry("wrong-type".into())
                .and_modify(|n| *n += 1)
                .or_insert(1);
            let message = format!(
                "a writer on {topic} publishes {} (the node reads {want}): its messages are not received",
                p.type_name
            );
            self.log(ros2_client::log::LogLevel::Warn, &message);
        }
    }

    /// One `DiagnosticStatus`: OK, WARN when messages were skipped since the last one or no
    /// IMU arrived for 2 s of wall time, the counters as values.
    fn publish_diagnostics(&mut self, header: &Header) -> Result<()> {
        let skipped: u64 = self.counters.skipped.values().sum();
        let imu_silent = self
            .last_imu_wall
            .is_none_or(|t| t.elapsed() > Duration::from_secs(2));
        let (level, message) = if imu_silent {
            (1, "no IMU message for 2 s".to_string())
        } else if skipped > self.skipped_at_diagnostics {
            (
                1,
                format!(
                    "{} message(s) skipped since the last report",
                    skipped - self.skipped_at_diagnostics
                ),
            )
        } else {
            (0, "mapping".to_string())
        };
        self.skipped_at_diagnostics = skipped;
        let c = &self.counters;
        let mut values = vec![
            ("imu".to_string(), c.imu.to_string()),
            ("poses".into(), c.poses.to_string()),
            ("observations".into(), c.observations.to_string()),
            ("goals_sent".into(), c.goals_sent.to_string()),
            ("goals_reached".into(), c.goals_reached.to_string()),
            ("goals_timed_out".into(), c.goals_timed_out.to_string()),
            ("resets".into(), c.resets.to_string()),
            (
                "goal_latency_ms_max".into(),
                format!("{:.3}", c.goal_latency_ms_max),
            ),
        ];
        for (reason, n) in &c.skipped {
            values.push((format!("skipped_{reason}"), n.to_string()));
        }
        let status = cdr::DiagnosticStatus {
            level,
            name: format!("{}: roughness mapping", self.config.ros.node_name),
            message,
            hardware_id: self.config.ros.node_name.clone(),
            values,
        };
        write(
            &self.io.diagnostics,
            cdr::encode_diagnostic_array(header, &[status], Endianness::Little),
            "the diagnostics",
        )
    }

    fn publish_state(&self) {
        let goal = self.mission.current();
        let state = State {
            node: &self.config.ros.node_name,
            clock: self.ingest.clock(),
            paused: self.mission.paused(),
            finished: self.mission.finished(),
            goal: goal.map(|g| g.target),
            goal_id: goal.map(|g| g.id),
            gp_observations: self.gp_observations,
            distance_remaining: self.distance_remaining,
            map_frame: &self.config.frames.map,
            mean_range: self.config.map.mean_range,
            std_range: self.config.map.std_range,
            counters: &self.counters,
        };
        let json = serde_json::to_string(&state).unwrap_or_default();
        let _ = write(
            &self.io.state,
            cdr::encode_string(&json, Endianness::Little),
            "the state",
        );
    }
}

/// Runs the node until `stop` is set or a `shutdown` command arrives, then writes the session
/// (docs/node.md); returns the counters.
pub fn run(run: NodeRun, stop: Arc<AtomicBool>) -> Result<Counters> {
    let NodeRun {
        config,
        out,
        resume,
    } = run;
    // The session to resume, read before anything goes on the network.
    let mut brain = Brain::new(config.clone())?;
    let mut resumed = 0;
    let mut observed = Vec::new();
    if let Some(dir) = &resume {
        let previous = uibo_io::session::read_observations(&dir.join("observations.csv"))?;
        let (refused, message) = brain.observe(&previous);
        if refused > 0 {
            return Err(NodeError::Config {
                path: dir.join("observations.csv").display().to_string(),
                message: format!(
                    "the GP refused {refused} of its observations: {}",
                    message.unwrap_or_default()
                ),
            });
        }
        resumed = previous.len() as u64;
        for o in &previous {
            observed.extend([o.pose.x, o.pose.y, 0.0, o.vibration].map(|v| v as f32));
        }
    }
    let participant = dds::participant(config.ros.domain, config.ros.network)?;
    let ros_error = |context: &str| {
        let context = context.to_string();
        move |e: String| NodeError::Dds {
            context: context.clone(),
            message: e,
        }
    };
    let context = ros2_client::Context::from_domain_participant(participant.clone())
        .map_err(|e| ros_error("creating the ROS 2 context")(e.to_string()))?;
    let name = NodeName::new("/", &config.ros.node_name)
        .map_err(|e| ros_error("the node name")(format!("{e:?}")))?;
    let mut ros = context
        .new_node(name, NodeOptions::new().enable_rosout(true))
        .map_err(|e| ros_error("creating the ROS 2 node")(format!("{e:?}")))?;
    let nav = match config.navigation.mode {
        GoalMode::Action => Some(Navigator::new(&mut ros, &config.navigation)?),
        GoalMode::GoalTopic => None,
    };
    let ep = Endpoints::new(participant)?;
    let t = &config.topics;
    let mut io = Io {
        imu: ep.reader(&t.imu.name, "sensor_msgs/msg/Imu", t.imu.qos)?,
        pose: ep.reader(&t.pose.name, t.pose_type.ros_type(), t.pose.qos)?,
        control: ep.reader(&t.control.name, "std_msgs/msg/String", t.control.qos)?,
        goal: ep.writer(&t.goal.name, "geometry_msgs/msg/PoseStamped", t.goal.qos)?,
        map_mean: ep.writer(
            &t.map_mean.name,
            "nav_msgs/msg/OccupancyGrid",
            t.map_mean.qos,
        )?,
        map_std: ep.writer(&t.map_std.name, "nav_msgs/msg/OccupancyGrid", t.map_std.qos)?,
        state: ep.writer(&t.state.name, "std_msgs/msg/String", t.state.qos)?,
        observations: ep.writer(
            &t.observations.name,
            "sensor_msgs/msg/PointCloud2",
            t.observations.qos,
        )?,
        diagnostics: ep.writer(
            &t.diagnostics.name,
            "diagnostic_msgs/msg/DiagnosticArray",
            t.diagnostics.qos,
        )?,
        filter: None,
    };
    let f = &config.costmap_filter;
    if f.enabled {
        let latched = crate::dds::Qos::latched(1);
        let mask = ep.writer(&f.mask_topic, "nav_msgs/msg/OccupancyGrid", latched)?;
        let info = ep.writer(&f.info_topic, "nav2_msgs/msg/CostmapFilterInfo", latched)?;
        let message = cdr::CostmapFilterInfo {
            header: Header {
                stamp: Time::default(),
                frame_id: config.frames.map.clone(),
            },
            filter_type: 1,
            filter_mask_topic: f.mask_topic.clone(),
            base: 100.0,
            multiplier: -1.0,
        };
        write(
            &info,
            cdr::encode_costmap_filter_info(&message, Endianness::Little),
            "the costmap filter info",
        )?;
        io.filter = Some((mask, info));
    }
    let mut poll = Poll::new().map_err(|e| ros_error("creating the poll")(e.to_string()))?;
    for (reader, token) in [
        (&mut io.imu, IMU),
        (&mut io.pose, POSE),
        (&mut io.control, CONTROL),
    ] {
        poll.registry()
            .register(reader, token, Interest::READABLE)
            .map_err(|e| ros_error("registering a reader")(e.to_string()))?;
    }
    let waker = rustdds::mio1::Waker::new(poll.registry(), BRAIN)
        .map_err(|e| ros_error("creating the poll's waker")(e.to_string()))?;
    let (requests, replies, handle) = brain.spawn(Some(Box::new(move || {
        let _ = waker.wake();
    })))?;
    let mut live = Live {
        ingest: Ingest::new(config.vibration.clone())?,
        mission: Mission::new(config.mission.clone()),
        config,
        io,
        ros,
        brain: requests,
        counters: Counters {
            resumed,
            ..Counters::default()
        },
        last_map: f64::NEG_INFINITY,
        last_pose: None,
        goal_log: Vec::new(),
        gp_observations: resumed as usize,
        path: Vec::new(),
        observed,
        last_imu_wall: None,
        skipped_at_diagnostics: 0,
        nav,
        distance_remaining: None,
    };
    if live.config.mission.start_paused {
        live.mission.set_paused(true);
        live.log(
            ros2_client::log::LogLevel::Info,
            "paused until \"start\" on the control topic",
        );
    }
    if resumed > 0 {
        let message = format!(
            "resumed {resumed} observations from {}",
            resume.as_deref().unwrap_or(Path::new("")).display()
        );
        live.log(ros2_client::log::LogLevel::Info, &message);
    }
    live.log(
        ros2_client::log::LogLevel::Info,
        &format!(
            "listening: IMU {}, pose {} ({}); goals on {}",
            live.config.topics.imu.name,
            live.config.topics.pose.name,
            live.config.topics.pose_type.ros_type(),
            live.config.topics.goal.name
        ),
    );
    live.publish_state();
    let mut events = Events::with_capacity(16);
    let mut result = Ok(());
    let mut graph_checked = Instant::now();
    let mut state_published = Instant::now();
    let mut wrong_writers = std::collections::BTreeSet::new();
    'outer: while !stop.load(Ordering::Relaxed) {
        if let Err(e) = poll.poll(&mut events, Some(Duration::from_millis(20)))
            && e.kind() != std::io::ErrorKind::Interrupted
        {
            result = Err(ros_error("polling")(e.to_string()));
            break;
        }
        // What arrived on both topics, in stamp order (a pose before an IMU sample of the same
        // stamp, as `uibo replay` reads a bag recorded so), so that each estimate sees the
        // speed of the poses before it whichever reader delivered first.
        let mut incoming = Vec::new();
        while let Ok(Some(s)) = live.io.imu.try_take_one() {
            let raw = s.into_value();
            incoming.push((header_stamp(&raw), 1u8, raw));
        }
        let batch = incoming.len() as u64;
        live.counters.imu_batch_max = live.counters.imu_batch_max.max(batch);
        while let Ok(Some(s)) = live.io.pose.try_take_one() {
            let raw = s.into_value();
            incoming.push((header_stamp(&raw), 0u8, raw));
        }
        incoming.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for (_, kind, raw) in incoming {
            if kind == 0 {
                live.on_pose(&raw);
            } else {
                live.on_imu(&raw);
            }
        }
        live.on_navigation();
        while let Ok(Some(s)) = live.io.control.try_take_one() {
            if live.on_control(&s.into_value()) {
                live.log(ros2_client::log::LogLevel::Info, "shutdown requested");
                break 'outer;
            }
        }
        while let Ok(reply) = replies.try_recv() {
            if let Err(e) = live.on_reply(reply) {
                result = Err(e);
                break 'outer;
            }
        }
        if graph_checked.elapsed() >= GRAPH_CHECK {
            graph_checked = Instant::now();
            live.check_writers(&ep, &mut wrong_writers);
        }
        if state_published.elapsed() >= STATE_HEARTBEAT {
            state_published = Instant::now();
            live.publish_state();
        }
    }
    live.publish_state();
    result?;
    // The end of the stream: the estimates still waiting are paired, the brain gets them, then
    // the session is written from the brain's final state.
    let goals = live.goal_rows();
    let Live {
        ingest,
        brain: requests,
        mut counters,
        path,
        config,
        ..
    } = live;
    let (tail, unpaired) = ingest.finish();
    counters.observations += tail.len() as u64;
    counters.unpaired = unpaired;
    let _ = requests.send(Request::Observe(tail));
    drop(requests);
    let mut brain = handle
        .join()
        .map_err(|_| NodeError::Thread("the planner thread panicked".into()))?;
    if let Some(Reply::Relearnt { .. }) = brain.settle() {
        counters.relearns += 1;
    }
    let points = uibo_io::session::map_points(config.planner.bounds, config.session.grid)?;
    let (mean, std) = brain.predict(&points)?;
    let data = uibo_io::replay::FieldData {
        observations: brain.observations().to_vec(),
        track: uibo_sim::field::PoseTrack::new(path),
        ..Default::default()
    };
    uibo_io::session::write_session(
        &out,
        &data,
        config.planner.bounds,
        config.session.grid,
        mean,
        std,
        &goals,
    )?;
    eprintln!(
        "[uibo-node] session written to {} ({} observations)",
        out.display(),
        data.observations.len()
    );
    Ok(counters)
}
