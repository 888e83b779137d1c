//! Goals through Nav2's `nav2_msgs/action/NavigateToPose` action (ros2-client's action client):
//! the goal is sent, its acceptance awaited (`navigation.accept_timeout`, wall seconds: it is
//! the server's liveness, not the robot's), then its result requested; feedback is read as it
//! comes. [`Navigator::poll`] never blocks; the control loop calls it every pass.
//!
//! The message layouts are Nav2's from Jazzy on (the result is `uint16 error_code`,
//! `string error_msg`).

use std::time::{Duration, Instant};

use ros2_client::action::{ActionClient, ActionClientQosPolicies};
use ros2_client::action_msgs::{GoalId, GoalStatusEnum};
use ros2_client::{ActionTypeName, Name, ServiceMapping};
use serde::{Deserialize, Serialize};

use crate::config::{NavigationSection, ServiceMappingName};
use crate::error::{NodeError, Result};

/// `builtin_interfaces/msg/Time` (and `Duration`: the same layout).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Stamp {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Stamp.
    pub stamp: Stamp,
    /// Frame.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Pose` (position, orientation as `x, y, z, w`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Position `x, y, z`.
    pub position: [f64; 3],
    /// Orientation quaternion `x, y, z, w`.
    pub orientation: [f64; 4],
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Header.
    pub header: Header,
    /// Pose.
    pub pose: Pose,
}

/// `nav2_msgs/action/NavigateToPose` goal.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NavigateGoal {
    /// Where.
    pub pose: PoseStamped,
    /// The behaviour tree (empty: Nav2's default).
    pub behavior_tree: String,
}
impl ros2_client::Message for NavigateGoal {}

/// `nav2_msgs/action/NavigateToPose` result (Jazzy on).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NavigateResult {
    /// Nav2's error code (0: none).
    pub error_code: u16,
    /// Its message.
    pub error_msg: String,
}
impl ros2_client::Message for NavigateResult {}

/// `nav2_msgs/action/NavigateToPose` feedback.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NavigateFeedback {
    /// The robot's pose.
    pub current_pose: PoseStamped,
    /// Time navigating.
    pub navigation_time: Stamp,
    /// Nav2's estimate of the time left.
    pub estimated_time_remaining: Stamp,
    /// Recoveries so far.
    pub number_of_recoveries: i16,
    /// Distance left (m).
    pub distance_remaining: f32,
}
impl ros2_client::Message for NavigateFeedback {}

/// What happened to the goal in flight.
#[derive(Debug, Clone, PartialEq)]
pub enum NavEvent {
    /// The server accepted it.
    Accepted,
    /// It succeeded: the robot is there.
    Succeeded,
    /// It was rejected, aborted or canceled, or the server did not answer in time.
    Failed(String),
    /// Feedback: the distance left (m).
    Feedback(f32),
}

enum Stage {
    Sent {
        request: ros2_client::service::RmwRequestId,
        at: Instant,
    },
    Running {
        result: ros2_client::service::RmwRequestId,
    },
}

/// The NavigateToPose client and the goal in flight.
pub struct Navigator {
    client: ActionClient<NavigateGoal, NavigateResult, NavigateFeedback>,
    behavior_tree: String,
    accept_timeout: Duration,
    goal: Option<(GoalId, Stage)>,
}

impl std::fmt::Debug for Navigator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Navigator")
            .field("in_flight", &self.goal.is_some())
            .finish_non_exhaustive()
    }
}

fn dds(context: &str, e: impl std::fmt::Debug) -> NodeError {
    NodeError::Dds {
        context: context.into(),
        message: format!("{e:?}"),
    }
}

impl Navigator {
    /// An action client of `settings.action` on `node`.
    pub fn new(node: &mut ros2_client::Node, settings: &NavigationSection) -> Result<Self> {
        let name = settings.action.trim_start_matches('/');
        let (namespace, base) = match name.rsplit_once('/') {
            Some((ns, base)) => (format!("/{ns}"), base.to_string()),
            None => ("/".to_string(), name.to_string()),
        };
        let action_name = Name::new(&namespace, &base)
            .map_err(|e| dds(&format!("the action name {}", settings.action), e))?;
        let reliable = ros2_client::QosProfile::publisher_default()
            .history(ros2_client::qos::History::KeepLast { depth: 10 });
        let latched = reliable
            .clone()
            .durability(ros2_client::qos::Durability::TransientLocal)
            .history(ros2_client::qos::History::KeepLast { depth: 1 });
        let qos = ActionClientQosPolicies {
            goal_service: reliable.clone(),
            result_service: reliable.clone(),
            cancel_service: reliable.clone(),
            feedback_subscription: reliable,
            status_subscription: latched,
        };
        let mapping = match settings.service_mapping {
            ServiceMappingName::Cyclone => ServiceMapping::Cyclone,
            ServiceMappingName::Enhanced => ServiceMapping::Enhanced,
            ServiceMappingName::Basic => ServiceMapping::Basic,
        };
        let client = node
            .create_action_client(
                mapping,
                &action_name,
                &ActionTypeName::new("nav2_msgs", "NavigateToPose"),
                qos,
            )
            .map_err(|e| dds("creating the NavigateToPose action client", e))?;
        Ok(Navigator {
            client,
            behavior_tree: settings.behavior_tree.clone(),
            accept_timeout: Duration::from_secs_f64(settings.accept_timeout),
            goal: None,
        })
    }

    /// Sends `pose` as the new goal (a goal in flight is forgotten: Nav2 preempts it).
    pub fn send(&mut self, pose: PoseStamped) -> Result<()> {
        let goal = NavigateGoal {
            pose,
            behavior_tree: self.behavior_tree.clone(),
        };
        let (request, goal_id) = self
            .client
            .send_goal(goal)
            .map_err(|e| dds("sending the NavigateToPose goal", e))?;
        self.goal = Some((
            goal_id,
            Stage::Sent {
                request,
                at: Instant::now(),
            },
        ));
        Ok(())
    }

    /// Whether a goal is in flight.
    pub fn in_flight(&self) -> bool {
        self.goal.is_some()
    }

    /// What happened since the last call (never blocks).
    pub fn poll(&mut self) -> Vec<NavEvent> {
        let mut events = Vec::new();
        let Some((goal_id, stage)) = self.goal.take() else {
            return events;
        };
        match stage {
            Stage::Sent { request, at } => match self.client.receive_goal_response(request) {
                Ok(Some(r)) if r.accepted => match self.client.request_result(goal_id) {
                    Ok(result) => {
                        events.push(NavEvent::Accepted);
                        self.goal = Some((goal_id, Stage::Running { result }));
                    }
                    Err(e) => events.push(NavEvent::Failed(format!(
                        "cannot request the result: {e:?}"
                    ))),
                },
                Ok(Some(_)) => events.push(NavEvent::Failed("rejected by the server".into())),
                Ok(None) if at.elapsed() > self.accept_timeout => {
                    events.push(NavEvent::Failed(format!(
                        "no answer from the server in {:.1} s",
                        self.accept_timeout.as_secs_f64()
                    )));
                }
                Ok(None) => self.goal = Some((goal_id, Stage::Sent { request, at })),
                Err(e) => events.push(NavEvent::Failed(format!("goal response: {e:?}"))),
            },
            Stage::Running { result } => {
                while let Ok(Some(f)) = self.client.receive_feedback(goal_id) {
                    events.push(NavEvent::Feedback(f.distance_remaining));
                }
                match self.client.receive_result(result) {
                    Ok(Some((GoalStatusEnum::Succeeded, _))) => events.push(NavEvent::Succeeded),
                    Ok(Some((status, r))) => events.push(NavEvent::Failed(format!(
                        "{status:?} (error {}: {})",
                        r.error_code, r.error_msg
                    ))),
                    Ok(None) => self.goal = Some((goal_id, Stage::Running { result })),
                    Err(e) => events.push(NavEvent::Failed(format!("result: {e:?}"))),
                }
            }
        }
        events
    }
}
