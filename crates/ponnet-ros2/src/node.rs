//! The transport: a ROS 2 node on `ros2-client` (RustDDS) that feeds [`RiskNode`] from
//! its subscriptions and publishes its answers.

use std::net::Ipv4Addr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::dds::{Context, Node, Publisher, Subscription};
use ros2_client::qos::History;
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, QosProfile};

use crate::convert;
use crate::msg::{CameraInfo, CollisionRisk, Image, PlacingRequest, Time};
use crate::risk::{RiskError, RiskMessages, RiskNode};

/// Which network interfaces DDS may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Network {
    /// Loopback only (127.0.0.1): unicast discovery to this host's participants, no
    /// multicast group joined or sent to (Linux's `lo` is not multicast-capable). For
    /// nodes on one machine, and for every test.
    Loopback,
    /// Every interface, with the standard multicast discovery: a robot's LAN.
    All,
}

/// QoS of the input subscriptions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum InputQos {
    /// Best effort, as ROS's sensor-data profile: matches best-effort and reliable camera
    /// drivers; a lost fragment loses the frame.
    SensorData,
    /// Reliable: matches reliable publishers only; nothing is lost on the way.
    Reliable,
}

/// Topic names (absolute, or relative to `/`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// `sensor_msgs/Image`, RGB.
    pub rgb: String,
    /// `sensor_msgs/Image`, depth registered to the RGB image (same size and intrinsics).
    pub depth: String,
    /// `sensor_msgs/CameraInfo` of the RGB image.
    pub camera_info: String,
    /// Prefix of the node's topics: it reads `<prefix>/request`
    /// (`ponnet_msgs/PlacingRequest`, reliable) and writes `<prefix>/collision_risk`
    /// (`ponnet_msgs/CollisionRisk`), `<prefix>/attention_rgb`, `<prefix>/attention_depth`
    /// (`mono8`), and with overlays `<prefix>/overlay_rgb`, `<prefix>/overlay_depth` (`rgb8`).
    pub output_prefix: String,
}

impl Topics {
    /// The node's topic `<output_prefix>/<leaf>` (`request`, `collision_risk`, …).
    pub fn output(&self, leaf: &str) -> String {
        format!("{}/{leaf}", self.output_prefix.trim_end_matches('/'))
    }
}

impl Default for Topics {
    /// A RealSense-style driver's names and `/ponnet` outputs.
    fn default() -> Self {
        Self {
            rgb: "/camera/color/image_raw".into(),
            depth: "/camera/aligned_depth_to_color/image_raw".into(),
            camera_info: "/camera/color/camera_info".into(),
            output_prefix: "/ponnet".into(),
        }
    }
}

/// Why the node could not start or run.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// A topic or node name breaks the ROS naming rules.
    #[error("{what} {name:?}: {message}")]
    Name {
        /// Which name.
        what: &'static str,
        /// The name given.
        name: String,
        /// The rule.
        message: String,
    },
    /// DDS could not create a participant, topic, reader or writer.
    #[error("DDS: {0}")]
    Dds(String),
    /// Polling the subscriptions failed.
    #[error("polling the subscriptions: {0}")]
    Poll(#[from] std::io::Error),
}

/// What the running node did, for the caller's log.
#[derive(Debug)]
pub enum NodeEvent {
    /// An answer was published.
    Published {
        /// The RGB image's stamp.
        stamp: Time,
        /// The answer.
        risk: CollisionRisk,
        /// From taking the completing image to the last publish.
        latency: Duration,
        /// Older pairs that completed in the same wake-up and were not scored (stale).
        dropped: usize,
    },
    /// A message or pair got no answer.
    Rejected {
        /// The topic whose message completed the pair (or failed to deserialise).
        topic: String,
        /// Why.
        error: String,
    },
    /// A camera info was received.
    CameraInfo,
    /// A placing request was accepted: it holds for the following pairs.
    Request(PlacingRequest),
}

/// A DDS context for `network` in `domain_id` (0–232).
pub fn context(domain_id: u16, network: Network) -> Result<Context, NodeError> {
    let mut builder = DomainParticipantBuilder::new(domain_id);
    if network == Network::Loopback {
        builder = builder
            .with_only_networks([Ipv4Addr::LOCALHOST])
            .same_host_loopback(true);
    }
    dds(Context::from_domain_participant(dds(builder.build())?))
}

/// `name` as an absolute ROS name.
fn ros_name(what: &'static str, name: &str) -> Result<Name, NodeError> {
    let absolute = if name.starts_with('/') {
        name.to_string()
    } else {
        format!("/{name}")
    };
    Name::parse(&absolute).map_err(|e| NodeError::Name {
        what,
        name: name.to_string(),
        message: format!("{e:?}"),
    })
}

fn dds<T, E: std::fmt::Display>(r: Result<T, E>) -> Result<T, NodeError> {
    r.map_err(|e| NodeError::Dds(e.to_string()))
}

/// The type names of the messages.
fn image_type() -> MessageTypeName {
    MessageTypeName::new("sensor_msgs", "Image")
}

/// Creates a topic, and a subscription on it.
fn subscribe<M: 'static>(
    node: &mut Node,
    what: &'static str,
    name: &str,
    type_name: MessageTypeName,
    qos: &QosProfile,
) -> Result<Subscription<M>, NodeError> {
    let topic = dds(node.create_topic(&ros_name(what, name)?, type_name, qos))?;
    dds(node.create_subscription(&topic, None))
}

/// Creates a topic, and a publisher on it.
fn advertise<M: serde::Serialize>(
    node: &mut Node,
    what: &'static str,
    name: &str,
    type_name: MessageTypeName,
) -> Result<Publisher<M>, NodeError> {
    let qos = QosProfile::publisher_default().history(History::KeepLast { depth: 2 });
    let topic = dds(node.create_topic(&ros_name(what, name)?, type_name, &qos))?;
    dds(node.create_publisher(&topic, None))
}

/// The publishers of the answers.
struct Outputs {
    risk: Publisher<CollisionRisk>,
    attention_rgb: Publisher<Image>,
    attention_depth: Publisher<Image>,
    overlay_rgb: Publisher<Image>,
    overlay_depth: Publisher<Image>,
}

impl Outputs {
    fn publish(&self, answer: RiskMessages) -> Result<(), NodeError> {
        let images = [
            (&self.attention_rgb, answer.attention_rgb),
            (&self.attention_depth, answer.attention_depth),
            (&self.overlay_rgb, answer.overlay_rgb),
            (&self.overlay_depth, answer.overlay_depth),
        ];
        for (publisher, image) in images {
            if let Some(image) = image {
                publisher
                    .publish(image)
                    .map_err(|e| NodeError::Dds(format!("{e:?}")))?;
            }
        }
        // The risk last: a planner that waits for it finds the maps already sent.
        self.risk
            .publish(answer.risk)
            .map_err(|e| NodeError::Dds(format!("{e:?}")))
    }
}

/// [`RiskNode`] on ROS 2 topics.
pub struct RosRiskNode {
    // Kept alive for as long as the subscriptions and publishers are used.
    _node: Node,
    topics: Topics,
    rgb: Subscription<Image>,
    depth: Subscription<Image>,
    camera_info: Subscription<CameraInfo>,
    request: Subscription<PlacingRequest>,
    outputs: Outputs,
    risk: RiskNode,
}

impl RosRiskNode {
    /// A node called `name` in `context`, reading `topics` with `qos`.
    pub fn new(
        context: &Context,
        name: &str,
        topics: Topics,
        qos: InputQos,
        risk: RiskNode,
    ) -> Result<Self, NodeError> {
        let node_name = NodeName::new("/", name).map_err(|e| NodeError::Name {
            what: "node name",
            name: name.to_string(),
            message: format!("{e:?}"),
        })?;
        let options = NodeOptions::new()
            .enable_rosout(false)
            .start_parameter_services(false);
        let mut node = dds(context.new_node(node_name, options))?;
        let input_qos = match qos {
            InputQos::SensorData => QosProfile::subscription_default(),
            InputQos::Reliable => QosProfile::publisher_default(),
        }
        .history(History::KeepLast { depth: 4 });
        let t = &topics;
        let rgb = subscribe(&mut node, "RGB topic", &t.rgb, image_type(), &input_qos)?;
        let depth = subscribe(&mut node, "depth topic", &t.depth, image_type(), &input_qos)?;
        let camera_info = subscribe(
            &mut node,
            "camera info topic",
            &t.camera_info,
            MessageTypeName::new("sensor_msgs", "CameraInfo"),
            &input_qos,
        )?;
        // A planner sends a request once: reliable, and the last one kept.
        let request_qos = QosProfile::publisher_default().history(History::KeepLast { depth: 1 });
        let request = subscribe(
            &mut node,
            "request topic",
            &t.output("request"),
            MessageTypeName::new("ponnet_msgs", "PlacingRequest"),
            &request_qos,
        )?;
        let outputs = Outputs {
            risk: advertise(
                &mut node,
                "output topic",
                &t.output("collision_risk"),
                MessageTypeName::new("ponnet_msgs", "CollisionRisk"),
            )?,
            attention_rgb: advertise(
                &mut node,
                "output topic",
                &t.output("attention_rgb"),
                image_type(),
            )?,
            attention_depth: advertise(
                &mut node,
                "output topic",
                &t.output("attention_depth"),
                image_type(),
            )?,
            overlay_rgb: advertise(
                &mut node,
                "output topic",
                &t.output("overlay_rgb"),
                image_type(),
            )?,
            overlay_depth: advertise(
                &mut node,
                "output topic",
                &t.output("overlay_depth"),
                image_type(),
            )?,
        };
        Ok(Self {
            _node: node,
            topics,
            rgb,
            depth,
            camera_info,
            request,
            outputs,
            risk,
        })
    }

    /// Serves until `stop` is set (checked every 100 ms), reporting to `on_event`. A bad
    /// message is reported and skipped; only a failing poll ends the loop.
    pub fn run(
        &mut self,
        stop: &AtomicBool,
        mut on_event: impl FnMut(NodeEvent),
    ) -> Result<(), NodeError> {
        const RGB: Token = Token(0);
        const DEPTH: Token = Token(1);
        const INFO: Token = Token(2);
        const REQUEST: Token = Token(3);
        let mut poll = Poll::new()?;
        poll.registry()
            .register(&mut self.rgb, RGB, Interest::READABLE)?;
        poll.registry()
            .register(&mut self.depth, DEPTH, Interest::READABLE)?;
        poll.registry()
            .register(&mut self.camera_info, INFO, Interest::READABLE)?;
        poll.registry()
            .register(&mut self.request, REQUEST, Interest::READABLE)?;
        let mut events = Events::with_capacity(8);
        while !stop.load(Ordering::Relaxed) {
            poll.poll(&mut events, Some(Duration::from_millis(100)))?;
            // Edge-triggered: drain every stream on each wake-up (cheap when empty).
            self.drain_requests(&mut on_event);
            self.drain_camera_info(&mut on_event);
            self.drain_images(&mut on_event);
        }
        Ok(())
    }

    fn drain_requests(&mut self, on_event: &mut impl FnMut(NodeEvent)) {
        let topic = || self.topics.output("request");
        loop {
            let event = match self.request.take() {
                Ok(Some((request, _))) => match self.risk.on_request(&request) {
                    Ok(()) => NodeEvent::Request(request),
                    Err(e) => NodeEvent::Rejected {
                        topic: topic(),
                        error: format!("{e}; the previous placement stays"),
                    },
                },
                Ok(None) => break,
                Err(e) => NodeEvent::Rejected {
                    topic: topic(),
                    error: format!("cannot read the message: {e:?}"),
                },
            };
            on_event(event);
        }
    }

    fn drain_camera_info(&mut self, on_event: &mut impl FnMut(NodeEvent)) {
        loop {
            match self.camera_info.take() {
                Ok(Some((info, _))) => {
                    self.risk.on_camera_info(info);
                    on_event(NodeEvent::CameraInfo);
                }
                Ok(None) => break,
                Err(e) => on_event(NodeEvent::Rejected {
                    topic: self.topics.camera_info.clone(),
                    error: format!("cannot read the message: {e:?}"),
                }),
            }
        }
    }

    /// Takes every queued image of both streams, pairs them, and answers the newest pair
    /// only: pairs that queued up during the last inference are stale and dropped (counted
    /// in the answer's event), so the answer latency stays one inference behind the camera.
    fn drain_images(&mut self, on_event: &mut impl FnMut(NodeEvent)) {
        let mut pairs = Vec::new();
        let mut completing = None;
        for rgb in [true, false] {
            loop {
                let taken = if rgb {
                    self.rgb.take()
                } else {
                    self.depth.take()
                };
                let image = match taken {
                    Ok(Some((image, _))) => image,
                    Ok(None) => break,
                    Err(e) => {
                        on_event(NodeEvent::Rejected {
                            topic: self.stream_topic(rgb).to_string(),
                            error: format!("cannot read the message: {e:?}"),
                        });
                        continue;
                    }
                };
                let start = Instant::now();
                let pair = if rgb {
                    self.risk.pair_rgb(image)
                } else {
                    self.risk.pair_depth(image)
                };
                if let Some(pair) = pair {
                    pairs.push(pair);
                    completing = Some((rgb, start));
                }
            }
        }
        let Some((rgb, start)) = completing else {
            return;
        };
        // The newest pair by the RGB stamp; the others are stale.
        pairs.sort_by_key(|(image, _)| image.header.stamp);
        let dropped = pairs.len() - 1;
        let (rgb_image, depth_image) = pairs.pop().expect("a pair completed");
        let event = match self.risk.process(&rgb_image, &depth_image) {
            Err(e) => rejected(self.error_topic(rgb, &e), &e),
            Ok(answer) => {
                let risk = answer.risk.clone();
                match self.outputs.publish(answer) {
                    Ok(()) => NodeEvent::Published {
                        stamp: risk.header.stamp,
                        risk,
                        latency: start.elapsed(),
                        dropped,
                    },
                    Err(e) => NodeEvent::Rejected {
                        topic: self.topics.output_prefix.clone(),
                        error: format!("publishing: {e}"),
                    },
                }
            }
        };
        on_event(event);
    }

    /// The topic whose message broke the rule: the image's (or camera info's) that the
    /// error names, else that of the image that completed the pair.
    fn error_topic(&self, completing_rgb: bool, error: &RiskError) -> &str {
        use crate::convert::ConvertError::{CameraInfo, Encoding, Invalid, Layout};
        match error {
            RiskError::Convert(
                Encoding { stream, .. } | Layout { stream, .. } | Invalid { stream, .. },
            ) => self.stream_topic(*stream == convert::RGB_STREAM),
            RiskError::Convert(CameraInfo(_)) | RiskError::NoCameraInfo => &self.topics.camera_info,
            _ => self.stream_topic(completing_rgb),
        }
    }

    fn stream_topic(&self, rgb: bool) -> &str {
        if rgb {
            &self.topics.rgb
        } else {
            &self.topics.depth
        }
    }
}

fn rejected(topic: &str, error: &RiskError) -> NodeEvent {
    NodeEvent::Rejected {
        topic: topic.to_string(),
        error: error.to_string(),
    }
}
