//! What the loopback test and the latency bench share: a synthetic RGB-D frame as ROS
//! messages with its camera info, the placing parameters, a DDS domain and topic names
//! of this process only, and the camera side of the conversation.
#![allow(dead_code)] // each user takes what it needs

pub mod cyclone;

use std::time::{Duration, Instant};

use ponnet_data::Intrinsics;
use ponnet_ros2::{
    CameraInfo, CollisionRisk, Header, Image, PlacingParams, PlacingRequest, Time, Topics,
};
use ros2_client::dds::rustdds::Topic;
use ros2_client::dds::{Context, Node, Publisher, Subscription};
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, QosProfile};

/// A `width × height` frame stamped `stamp`: a byte pattern in `rgb_encoding` (3 bytes per
/// pixel) and a tilted table about 1 m away as `16UC1` millimetres.
pub fn frame(width: u32, height: u32, stamp: Time, rgb_encoding: &str) -> (Image, Image) {
    let header = Header {
        stamp,
        frame_id: "camera_color_optical_frame".into(),
    };
    let rgb: Vec<u8> = (0..width * height * 3)
        .map(|i| (i * 7 % 251) as u8)
        .collect();
    let depth: Vec<u8> = (0..width * height)
        .flat_map(|i| (1000 + (i / width) as u16 * 3).to_le_bytes())
        .collect();
    let image = |encoding: &str, bytes_per_pixel: u32, data: Vec<u8>| Image {
        header: header.clone(),
        height,
        width,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: width * bytes_per_pixel,
        data,
    };
    (image(rgb_encoding, 3, rgb), image("16UC1", 2, depth))
}

/// The pinhole intrinsics of [`camera_info`].
pub fn intrinsics(width: u32, height: u32) -> Intrinsics {
    Intrinsics {
        fx: 0.9 * width as f32,
        fy: 0.9 * width as f32,
        cx: width as f32 / 2.0,
        cy: height as f32 / 2.0,
    }
}

/// A calibrated camera of `width × height`.
pub fn camera_info(width: u32, height: u32) -> CameraInfo {
    let k = intrinsics(width, height);
    let (fx, fy, cx, cy) = (k.fx as f64, k.fy as f64, k.cx as f64, k.cy as f64);
    CameraInfo {
        width,
        height,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        ..CameraInfo::default()
    }
}

/// Placing a target of `target` (`w,h,l` metres) in `roi` (`x,y,w,h`) with the camera
/// `camera_height` metres high.
pub fn params(roi: &str, target: &str, camera_height: f32) -> PlacingParams {
    PlacingParams {
        roi: roi.parse().unwrap(),
        target: target.parse().unwrap(),
        camera_height,
    }
}

/// A DDS domain and topic names of this process only: parallel runs on one host stay apart.
pub fn scope(tag: &str) -> (u16, Topics) {
    let pid = std::process::id();
    let ns = format!("/ponnet_{tag}_{pid}");
    let topics = Topics {
        rgb: format!("{ns}/color"),
        depth: format!("{ns}/depth"),
        camera_info: format!("{ns}/camera_info"),
        output_prefix: format!("{ns}/out"),
    };
    (150 + (pid % 80) as u16, topics)
}

/// The camera node: publishes frames and camera info, reads the answers (reliable).
pub struct Camera {
    node: Node,
    topics: Topics,
    info: CameraInfo,
    rgb: Publisher<Image>,
    depth: Publisher<Image>,
    camera_info: Publisher<CameraInfo>,
    request: Publisher<PlacingRequest>,
    /// `<prefix>/collision_risk`.
    pub risk: Subscription<CollisionRisk>,
}

impl Camera {
    /// A camera node in `context` on `topics`, sending `info` with every frame.
    pub fn new(context: &Context, topics: &Topics, info: CameraInfo) -> Self {
        let options = NodeOptions::new()
            .enable_rosout(false)
            .start_parameter_services(false);
        let mut node = context
            .new_node(NodeName::new("/", "camera_test").unwrap(), options)
            .unwrap();
        let image = || MessageTypeName::new("sensor_msgs", "Image");
        let rgb = publisher(&mut node, &topics.rgb, image());
        let depth = publisher(&mut node, &topics.depth, image());
        let camera_info = publisher(
            &mut node,
            &topics.camera_info,
            MessageTypeName::new("sensor_msgs", "CameraInfo"),
        );
        let request = publisher(
            &mut node,
            &topics.output("request"),
            MessageTypeName::new("ponnet_msgs", "PlacingRequest"),
        );
        let risk = subscription(
            &mut node,
            &topics.output("collision_risk"),
            MessageTypeName::new("ponnet_msgs", "CollisionRisk"),
        );
        Self {
            node,
            topics: topics.clone(),
            info,
            rgb,
            depth,
            camera_info,
            request,
            risk,
        }
    }

    /// Sends a placing request (lost if sent before the node's reader matched).
    pub fn request(&self, p: &PlacingParams) {
        let _ = self.request.publish(PlacingRequest::from(p));
    }

    /// A subscription to the output image `<prefix>/<leaf>`.
    pub fn output_image(&mut self, leaf: &str) -> Subscription<Image> {
        let name = self.topics.output(leaf);
        subscription(
            &mut self.node,
            &name,
            MessageTypeName::new("sensor_msgs", "Image"),
        )
    }

    /// Sends the camera info, then the two images (a write before the readers match is lost,
    /// which the callers' retries cover).
    pub fn publish(&self, rgb: &Image, depth: &Image) {
        let _ = self.camera_info.publish(self.info.clone());
        let _ = self.rgb.publish(rgb.clone());
        let _ = self.depth.publish(depth.clone());
    }

    /// Publishes the frame until the answer for its stamp arrives, re-sending every
    /// `resend`; panics after `deadline`. Returns the time from the first send.
    pub fn round_trip(
        &self,
        rgb: &Image,
        depth: &Image,
        resend: Duration,
        deadline: Duration,
    ) -> (CollisionRisk, Duration) {
        let start = Instant::now();
        loop {
            self.publish(rgb, depth);
            let sent = Instant::now();
            while sent.elapsed() < resend {
                match self.risk.take() {
                    Ok(Some((risk, _))) if risk.header.stamp == rgb.header.stamp => {
                        return (risk, start.elapsed());
                    }
                    Ok(Some(_)) => {}
                    _ => std::thread::sleep(Duration::from_micros(200)),
                }
            }
            assert!(
                start.elapsed() < deadline,
                "no answer for stamp {:?} within {deadline:?}",
                rgb.header.stamp
            );
        }
    }
}

/// A reliable topic `name` of type `t`.
fn topic(node: &Node, name: &str, t: MessageTypeName) -> Topic {
    let qos = QosProfile::publisher_default();
    node.create_topic(&Name::parse(name).unwrap(), t, &qos)
        .unwrap()
}

fn publisher<M: serde::Serialize>(node: &mut Node, name: &str, t: MessageTypeName) -> Publisher<M> {
    let topic = topic(node, name, t);
    node.create_publisher(&topic, None).unwrap()
}

fn subscription<M: 'static>(node: &mut Node, name: &str, t: MessageTypeName) -> Subscription<M> {
    let topic = topic(node, name, t);
    node.create_subscription(&topic, None).unwrap()
}

/// The devices of /proc/net/igmp listing `group` (an IPv4 group, little-endian hex).
pub fn devices_in_group(igmp: &str, group: &str) -> Vec<String> {
    let mut device = String::new();
    let mut out = Vec::new();
    for line in igmp.lines().skip(1) {
        if line.starts_with(char::is_numeric) {
            device = line.split_whitespace().nth(1).unwrap_or("").to_string();
        } else if line.split_whitespace().next() == Some(group) {
            out.push(device.clone());
        }
    }
    out
}

/// Panics if an interface joined the DDS multicast group 239.255.0.1 (see
/// [`multicast_off_lo`]).
pub fn assert_no_multicast_off_lo() {
    if let Some(e) = multicast_off_lo() {
        panic!("{e}");
    }
}

/// What joined the DDS multicast group 239.255.0.1 on an interface other than `lo`, if
/// anything: this host's /proc/net/igmp, so every process's joins (Linux; elsewhere nothing
/// is checked). A join on `lo` stays on the host, multicast-capable or not (RustDDS joins a
/// multicast-capable `lo`; Linux also lets a socket join a `lo` without IFF_MULTICAST, where
/// no multicast packet moves): only other interfaces fail the check.
pub fn multicast_off_lo() -> Option<String> {
    let igmp = std::fs::read_to_string("/proc/net/igmp").ok()?;
    let joined = devices_in_group(&igmp, "0100FFEF");
    (!joined.iter().all(|d| d == "lo"))
        .then(|| format!("DDS multicast group joined on {joined:?}:\n{igmp}"))
}
