//! The node's DDS plumbing: a participant that can be kept on loopback, ROS 2 topic and type
//! names, the QoS profiles of the topics it reads and writes, and readers and writers that move
//! raw CDR so that every message is decoded and encoded by `uibo_io::ros2::cdr` (the decoders
//! `uibo replay` uses on bags).

use std::convert::Infallible;
use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration as StdDuration;

use bytes::Bytes;
use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{
    DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, TopicKind,
};
use serde::Deserialize;

use crate::error::{NodeError, Result};

/// One serialised message as it travels in a ROS 2 bag: the 4-byte encapsulation header
/// (representation id, two option bytes) followed by the CDR body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawCdr(pub Vec<u8>);

/// The rustdds adapter that hands a reader's samples over as [`RawCdr`], decoding nothing.
#[derive(Debug, Clone, Copy)]
pub struct RawAdapter;

/// The decoder of [`RawAdapter`]: it copies the bytes behind the header it rebuilds.
#[derive(Debug, Clone, Copy)]
pub struct RawDecoder;

impl DeserializerAdapter<RawCdr> for RawAdapter {
    type Error = Infallible;
    type Decoded = RawCdr;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[
            RepresentationIdentifier::CDR_LE,
            RepresentationIdentifier::CDR_BE,
        ]
    }

    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl DefaultDecoder<RawCdr> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl<'de> Decode<'de, RawCdr> for RawDecoder {
    type Error = Infallible;

    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> std::result::Result<RawCdr, Infallible> {
        let id = encoding.to_bytes();
        let mut message = Vec::with_capacity(4 + input_bytes.len());
        message.extend_from_slice(&[id[0], id[1], 0, 0]);
        message.extend_from_slice(input_bytes);
        Ok(RawCdr(message))
    }
}

/// Why a message could not be handed to a writer: it is not little-endian CDR with a header.
#[derive(Debug, thiserror::Error)]
#[error("the node writes little-endian CDR only (message starts {start:02x?})")]
pub struct NotCdrLe {
    start: Vec<u8>,
}

impl SerializerAdapter<RawCdr> for RawAdapter {
    type Error = NotCdrLe;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    fn to_bytes(value: &RawCdr) -> std::result::Result<Bytes, NotCdrLe> {
        match value.0.get(..4) {
            Some([0, 1, _, _]) => Ok(Bytes::copy_from_slice(value.0.get(4..).unwrap_or(&[]))),
            _ => Err(NotCdrLe {
                start: value.0.iter().take(4).copied().collect(),
            }),
        }
    }
}

/// A reader of raw CDR samples.
pub type RawReader = rustdds::no_key::SimpleDataReader<RawCdr, RawAdapter>;
/// A writer of raw CDR samples.
pub type RawWriter = rustdds::no_key::DataWriter<RawCdr, RawAdapter>;

/// How the participant reaches its peers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Network {
    /// Every interface rustdds finds (multicast discovery where available): a robot's usual
    /// set-up.
    #[default]
    All,
    /// 127.0.0.1 only: no interface other than loopback is advertised or used for multicast
    /// (on Linux `lo` has no MULTICAST flag, so no multicast at all), and discovery goes to the
    /// well-known unicast ports on 127.0.0.1.
    Loopback,
}

/// A DDS participant on `domain`, restricted to loopback with [`Network::Loopback`].
///
/// rustdds binds its listening sockets to `0.0.0.0` whatever the restriction (its documented
/// behaviour: the filter governs what is advertised and where multicast goes, it is no ACL);
/// the interop test therefore runs both peers in a network namespace that has only `lo`.
pub fn participant(domain: u16, network: Network) -> Result<DomainParticipant> {
    let mut builder = DomainParticipantBuilder::new(domain).same_host_loopback(true);
    if network == Network::Loopback {
        builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    builder.build().map_err(|e| NodeError::Dds {
        context: format!("creating the DDS participant on domain {domain}"),
        message: e.to_string(),
    })
}

/// The DDS topic name of the ROS 2 topic `name` (`/imu` → `rt/imu`).
pub fn dds_topic_name(name: &str) -> String {
    format!("rt/{}", name.trim_start_matches('/'))
}

/// The DDS type name of the ROS 2 message type `package/msg/Type`
/// (`sensor_msgs/msg/Imu` → `sensor_msgs::msg::dds_::Imu_`).
pub fn dds_type_name(ros_type: &str) -> String {
    let mut parts: Vec<&str> = ros_type.split('/').collect();
    let last = parts.pop().unwrap_or_default();
    let mut name = parts.join("::");
    name.push_str("::dds_::");
    name.push_str(last);
    name.push('_');
    name
}

/// The QoS of a topic, in the terms of ROS 2's profiles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Qos {
    /// Reliable (`true`) or best effort.
    pub reliable: bool,
    /// Transient local (late joiners get the last samples) or volatile.
    pub transient_local: bool,
    /// Keep-last depth.
    pub depth: i32,
}

impl Qos {
    /// ROS 2's sensor-data profile (best effort, volatile, keep last 5), with the depth the
    /// reader keeps while the node is busy.
    pub const fn sensor_data(depth: i32) -> Qos {
        Qos {
            reliable: false,
            transient_local: false,
            depth,
        }
    }

    /// AMCL's `/amcl_pose` and a map publisher's profile: reliable, transient local, keep last.
    pub const fn latched(depth: i32) -> Qos {
        Qos {
            reliable: true,
            transient_local: true,
            depth,
        }
    }

    /// ROS 2's default profile: reliable, volatile, keep last `depth`.
    pub const fn reliable(depth: i32) -> Qos {
        Qos {
            reliable: true,
            transient_local: false,
            depth,
        }
    }

    /// The rustdds policies.
    pub fn policies(self) -> QosPolicies {
        let reliability = if self.reliable {
            Reliability::Reliable {
                max_blocking_time: rustdds::Duration::from_std(StdDuration::from_millis(100)),
            }
        } else {
            Reliability::BestEffort
        };
        let durability = if self.transient_local {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        };
        QosPolicyBuilder::new()
            .reliability(reliability)
            .durability(durability)
            .history(History::KeepLast {
                depth: self.depth.max(1),
            })
            .build()
    }
}

/// Where the node's readers and writers are made.
pub struct Endpoints {
    participant: DomainParticipant,
    subscriber: rustdds::Subscriber,
    publisher: rustdds::Publisher,
}

impl std::fmt::Debug for Endpoints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Endpoints")
            .field("domain", &self.participant.domain_id())
            .finish_non_exhaustive()
    }
}

impl Endpoints {
    /// A subscriber and a publisher on `participant`.
    pub fn new(participant: DomainParticipant) -> Result<Self> {
        let dds = |context: &str| {
            let context = context.to_string();
            move |e: rustdds::dds::CreateError| NodeError::Dds {
                context,
                message: e.to_string(),
            }
        };
        let qos = QosPolicyBuilder::new().build();
        let subscriber = participant
            .create_subscriber(&qos)
            .map_err(dds("creating the DDS subscriber"))?;
        let publisher = participant
            .create_publisher(&qos)
            .map_err(dds("creating the DDS publisher"))?;
        Ok(Endpoints {
            participant,
            subscriber,
            publisher,
        })
    }

    /// The participant.
    pub fn participant(&self) -> &DomainParticipant {
        &self.participant
    }

    fn topic(&self, name: &str, ros_type: &str, qos: Qos) -> Result<rustdds::Topic> {
        self.participant
            .create_topic(
                dds_topic_name(name),
                dds_type_name(ros_type),
                &qos.policies(),
                TopicKind::NoKey,
            )
            .map_err(|e| NodeError::Dds {
                context: format!("creating topic {name} ({ros_type})"),
                message: e.to_string(),
            })
    }

    /// A raw reader of topic `name` with message type `ros_type`.
    pub fn reader(&self, name: &str, ros_type: &str, qos: Qos) -> Result<RawReader> {
        let topic = self.topic(name, ros_type, qos)?;
        self.subscriber
            .create_simple_datareader_no_key::<RawCdr, RawAdapter>(&topic, Some(qos.policies()))
            .map_err(|e| NodeError::Dds {
                context: format!("subscribing to {name} ({ros_type})"),
                message: e.to_string(),
            })
    }

    /// A raw writer of topic `name` with message type `ros_type`.
    pub fn writer(&self, name: &str, ros_type: &str, qos: Qos) -> Result<RawWriter> {
        let topic = self.topic(name, ros_type, qos)?;
        self.publisher
            .create_datawriter_no_key::<RawCdr, RawAdapter>(&topic, Some(qos.policies()))
            .map_err(|e| NodeError::Dds {
                context: format!("publishing {name} ({ros_type})"),
                message: e.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_names_map_to_dds_names() {
        assert_eq!(dds_topic_name("/imu/data"), "rt/imu/data");
        assert_eq!(dds_topic_name("amcl_pose"), "rt/amcl_pose");
        assert_eq!(
            dds_type_name("sensor_msgs/msg/Imu"),
            "sensor_msgs::msg::dds_::Imu_"
        );
        assert_eq!(
            dds_type_name("nav2_msgs/msg/CostmapFilterInfo"),
            "nav2_msgs::msg::dds_::CostmapFilterInfo_"
        );
    }

    #[test]
    fn raw_cdr_round_trips_through_the_adapter() {
        let body = [1u8, 2, 3, 4, 5];
        let raw = RawDecoder
            .decode_bytes(&body, RepresentationIdentifier::CDR_LE)
            .unwrap();
        assert_eq!(raw.0, [0, 1, 0, 0, 1, 2, 3, 4, 5]);
        let back = <RawAdapter as SerializerAdapter<RawCdr>>::to_bytes(&raw).unwrap();
        assert_eq!(&back[..], &body);
        let big = RawCdr(vec![0, 0, 0, 0, 9]);
        assert!(<RawAdapter as SerializerAdapter<RawCdr>>::to_bytes(&big).is_err());
    }
}
