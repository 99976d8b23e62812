//! `ponnet-ros2`: the PonNet node; it serves until it is killed (Ctrl-C).

use std::path::PathBuf;
use std::process::ExitCode;
use std::str::FromStr;
use std::sync::atomic::AtomicBool;

use burn::tensor::Device;
use clap::{CommandFactory, Parser};
use ponnet_data::{Roi, TargetSize};
use ponnet_model::PonNet;
use ponnet_ros2::ros_args::{self, ParamSpec};
use ponnet_ros2::{InputQos, Network, NodeEvent, PlacingParams, RiskNode, RosRiskNode, Topics};

const DEFAULT_NODE_NAME: &str = "ponnet";

/// PonNet as a ROS 2 node: RGB + registered depth images and camera info in, calibrated
/// p(damaging collision), the decision and attention maps out.
///
/// Every flag is also a ROS 2 parameter of the same name (`--camera-height` is
/// `camera_height`): `--ros-args -p camera_height:=1.1 --params-file ponnet.yaml`.
#[derive(Parser, Debug)]
#[command(name = "ponnet-ros2", version)]
struct Args {
    /// Trained checkpoint (`ponnet train`, or `ponnet calibrate` for a calibrated one).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Placing area in the RGB image, `x,y,w,h` pixels. With `--target` and
    /// `--camera-height`; without the three, the node waits for a `<prefix>/request`.
    #[arg(long, allow_hyphen_values = true, value_parser = Roi::from_str,
          requires_all = ["target", "camera_height"])]
    roi: Option<Roi>,
    /// Target size `w,h,l` in metres.
    #[arg(long, allow_hyphen_values = true, value_parser = TargetSize::from_str,
          requires_all = ["roi", "camera_height"])]
    target: Option<TargetSize>,
    /// Camera height above the floor, metres.
    #[arg(long, allow_negative_numbers = true, value_parser = ponnet_data::parse_camera_height,
          requires_all = ["roi", "target"])]
    camera_height: Option<f32>,
    /// RGB `sensor_msgs/Image` topic (rgb8, bgr8, rgba8, bgra8).
    #[arg(long, default_value_t = Topics::default().rgb)]
    rgb_topic: String,
    /// Depth `sensor_msgs/Image` topic registered to the RGB image (16UC1 mm, 32FC1 m).
    #[arg(long, default_value_t = Topics::default().depth)]
    depth_topic: String,
    /// `sensor_msgs/CameraInfo` topic of the RGB image.
    #[arg(long, default_value_t = Topics::default().camera_info)]
    camera_info_topic: String,
    /// Prefix of the node's topics (`<prefix>/request` in; `<prefix>/collision_risk`,
    /// `/attention_rgb`, … out).
    #[arg(long, default_value_t = Topics::default().output_prefix)]
    output_prefix: String,
    /// RGB and depth pair when their stamps are at most this far apart (milliseconds).
    #[arg(long, default_value_t = 20.0)]
    sync_tolerance_ms: f64,
    /// Also publish the attention maps blended over the ROI (`overlay_rgb`, `overlay_depth`).
    #[arg(long)]
    overlays: bool,
    /// QoS of the input subscriptions.
    #[arg(long, value_enum, default_value_t = InputQos::SensorData)]
    qos: InputQos,
    /// Network interfaces DDS uses.
    #[arg(long, value_enum, default_value_t = Network::All)]
    network: Network,
    /// DDS domain (`ROS_DOMAIN_ID`), 0–232.
    #[arg(long, env = "ROS_DOMAIN_ID", default_value_t = 0,
          value_parser = clap::value_parser!(u16).range(0..=232))]
    domain_id: u16,
    /// Node name (also `--ros-args -r __node:=NAME`).
    #[arg(long, default_value = DEFAULT_NODE_NAME)]
    node_name: String,
}

fn main() -> ExitCode {
    let args = match ros_command_line() {
        Ok(args) => Args::parse_from(args),
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The command line with its `--ros-args` part as the flags it sets (every flag is also a
/// ROS parameter of the same name, `-` → `_`).
fn ros_command_line() -> Result<Vec<String>, Box<dyn std::error::Error>> {
    let args = std::env::args_os()
        .map(|a| {
            a.into_string()
                .map_err(|a| format!("argument {a:?} is not UTF-8"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let command = Args::command();
    let params: Vec<ParamSpec> = command
        .get_arguments()
        .filter_map(|a| {
            Some(ParamSpec {
                name: a.get_long()?.replace('-', "_"),
                takes_value: a.get_action().takes_values(),
            })
        })
        .collect();
    Ok(ros_args::expand(args, &params, DEFAULT_NODE_NAME)?)
}

fn run(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    let tolerance = args.sync_tolerance_ms;
    if !(tolerance.is_finite() && (0.0..=10_000.0).contains(&tolerance)) {
        return Err(format!("--sync-tolerance-ms {tolerance}: must be within 0..=10000").into());
    }
    let device = Device::flex();
    let model = PonNet::from_checkpoint(&args.checkpoint, None, &device)?.into_inference();
    let params = match (args.roi, args.target, args.camera_height) {
        (Some(roi), Some(target), Some(camera_height)) => Some(PlacingParams {
            roi,
            target,
            camera_height,
        }),
        _ => None,
    };
    let risk = RiskNode::new(
        model,
        params,
        (tolerance * 1e6).round() as i64,
        args.overlays,
        &device,
    )?;
    let topics = Topics {
        rgb: args.rgb_topic,
        depth: args.depth_topic,
        camera_info: args.camera_info_topic,
        output_prefix: args.output_prefix,
    };
    let context = ponnet_ros2::context(args.domain_id, args.network)?;
    let mut node = RosRiskNode::new(&context, &args.node_name, topics.clone(), args.qos, risk)?;
    eprintln!(
        "ponnet-ros2: node /{} in domain {} ({:?} network): {} + {} + {} → {}",
        args.node_name,
        args.domain_id,
        args.network,
        topics.rgb,
        topics.depth,
        topics.camera_info,
        topics.output("collision_risk")
    );
    let mut camera_info_seen = false;
    node.run(&AtomicBool::new(false), |event| match event {
        NodeEvent::Published {
            stamp,
            risk,
            latency,
            dropped,
        } => eprintln!(
            "{}.{:09}: p(DC) = {:.4} → {} ({:.1} ms{})",
            stamp.sec,
            stamp.nanosec,
            risk.p_dc,
            if risk.damaging_collision {
                "do not place"
            } else {
                "place"
            },
            latency.as_secs_f64() * 1e3,
            match dropped {
                0 => String::new(),
                n => format!("; {n} stale pairs dropped"),
            }
        ),
        NodeEvent::Rejected { topic, error } => eprintln!("{topic}: {error}"),
        NodeEvent::CameraInfo if !camera_info_seen => {
            camera_info_seen = true;
            eprintln!("{}: camera info received", topics.camera_info);
        }
        NodeEvent::CameraInfo => {}
        NodeEvent::Request(r) => eprintln!(
            "placing request: ROI {},{},{},{}, target {}x{}x{} m, camera height {} m",
            r.roi.x_offset,
            r.roi.y_offset,
            r.roi.width,
            r.roi.height,
            r.target_width,
            r.target_height,
            r.target_length,
            r.camera_height
        ),
    })?;
    Ok(())
}
