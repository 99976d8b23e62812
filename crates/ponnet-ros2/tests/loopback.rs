//! The node over real DDS, on the loopback interface only: a camera node publishes one
//! RGB-D frame and its camera info; the PonNet node's answer must be `predict`'s on the
//! same frame; a placing request changes what the next frames are scored for, a bad one is
//! reported and changes nothing. A frame in an unsupported encoding is reported, not
//! answered. No multicast group is joined off `lo` (checked in /proc/net/igmp; a join on
//! `lo` stays on the host) and every wait has a deadline.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use burn::tensor::Device;
use ponnet_data::{DepthFrame, Frame, RgbFrame, live_input, map_values};
use ponnet_model::Preset;
use ponnet_ros2::{
    Image, InputQos, Network, NodeEvent, PlacingParams, RiskNode, RosRiskNode, Time,
};
use ros2_client::dds::Subscription;

use common::{Camera, camera_info, devices_in_group, frame, intrinsics, params, scope};

const W: u32 = 96;
const H: u32 = 72;
const ROI: &str = "24,16,48,48";
const DEADLINE: Duration = Duration::from_secs(60);

/// `predict` on the frame of two image messages: p(DC) and the two maps.
fn reference(
    model: &ponnet_model::PonNet,
    rgb: &Image,
    depth: &Image,
    p: &PlacingParams,
) -> (f32, Vec<f32>, Vec<f32>) {
    let device = Device::flex();
    let millimetres: Vec<u16> = depth
        .data
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .collect();
    let (rgb_frame, depth_frame) = (
        RgbFrame::new(W, H, rgb.data.clone()).unwrap(),
        DepthFrame::from_u16(W, H, &millimetres, 0.001).unwrap(),
    );
    let input = live_input(
        &Frame {
            rgb: &rgb_frame,
            depth: &depth_frame,
            intrinsics: intrinsics(W, H),
            roi: p.roi,
            target: p.target,
            camera_height: p.camera_height,
        },
        model.config().input_size,
        &device,
    )
    .unwrap();
    let out = model.clone().into_inference().predict(input);
    (
        out.p_dc.into_scalar(),
        map_values(out.att_r).unwrap(),
        map_values(out.att_d).unwrap(),
    )
}

#[test]
fn igmp_groups_are_read_per_device() {
    let igmp = "Idx\tDevice    : Count Querier\tGroup    Users Timer\tReporter\n\
                1\tlo        :     1      V3\n\t\t\t\t010000E0     1 0:00000000\t\t0\n\
                4\teth0      :     2      V3\n\t\t\t\t0100FFEF     1 0:00000000\t\t0\n\
                \t\t\t\t010000E0     1 0:00000000\t\t0\n";
    assert_eq!(devices_in_group(igmp, "0100FFEF"), vec!["eth0".to_string()]);
    assert!(devices_in_group(igmp, "0200FFEF").is_empty());
}

/// The first event `pick` accepts, re-doing `send` every 200 ms until then.
fn wait_for<T>(
    events: &mpsc::Receiver<NodeEvent>,
    what: &str,
    mut send: impl FnMut(),
    mut pick: impl FnMut(NodeEvent) -> Option<T>,
) -> T {
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < DEADLINE,
            "{what}: not within {DEADLINE:?}"
        );
        send();
        std::thread::sleep(Duration::from_millis(200));
        if let Some(found) = events.try_iter().find_map(&mut pick) {
            return found;
        }
    }
}

/// The newest image of `stamp` on `sub`, waiting until `deadline` from `start`.
fn image_of(sub: &Subscription<Image>, stamp: Time, start: Instant) -> Image {
    loop {
        while let Ok(Some((image, _))) = sub.take() {
            if image.header.stamp == stamp {
                return image;
            }
        }
        assert!(
            start.elapsed() < DEADLINE,
            "no output image for {stamp:?} within {DEADLINE:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn node_answers_like_predict_over_loopback_dds() {
    let device = Device::flex();
    let model = Preset::Tiny.config().init(&device);
    let size = model.config().input_size;
    let (domain, topics) = scope("test");

    // The PonNet node, serving in its own thread until `stop`.
    let stop = Arc::new(AtomicBool::new(false));
    let (events_tx, events) = mpsc::channel::<NodeEvent>();
    let server = {
        let (model, topics, stop) = (model.clone().into_inference(), topics.clone(), stop.clone());
        let device = device.clone();
        std::thread::spawn(move || {
            let params = params(ROI, "0.07,0.12,0.07", 1.1);
            let risk = RiskNode::new(model, Some(params), 5_000_000, true, &device).unwrap();
            let context = ponnet_ros2::context(domain, Network::Loopback).unwrap();
            let mut node =
                RosRiskNode::new(&context, "ponnet_test", topics, InputQos::SensorData, risk)
                    .unwrap();
            node.run(&stop, |e| {
                let _ = events_tx.send(e);
            })
            .unwrap();
        })
    };

    // The camera side: another DDS participant of this process, loopback only too.
    let context = ponnet_ros2::context(domain, Network::Loopback).unwrap();
    let mut camera = Camera::new(&context, &topics, camera_info(W, H));
    let att_r_sub = camera.output_image("attention_rgb");
    let att_d_sub = camera.output_image("attention_depth");
    let overlay_sub = camera.output_image("overlay_rgb");

    // Re-sent until answered: best-effort input may drop a frame while readers match.
    let stamp = Time {
        sec: 1_700_000_000,
        nanosec: 5,
    };
    let (rgb, depth) = frame(W, H, stamp, "rgb8");
    let start = Instant::now();
    let (risk, _) = camera.round_trip(&rgb, &depth, Duration::from_millis(300), DEADLINE);
    let (att_r, att_d) = (
        image_of(&att_r_sub, stamp, start),
        image_of(&att_d_sub, stamp, start),
    );
    let overlay = image_of(&overlay_sub, stamp, start);
    // Both participants are up: no interface but `lo` joined the DDS multicast group
    // 239.255.0.1 (what joins `lo` stays on the host).
    common::assert_no_multicast_off_lo();

    // The same frame through the library's robot path.
    let p = params(ROI, "0.07,0.12,0.07", 1.1);
    let (want_p, want_att_r, want_att_d) = reference(&model, &rgb, &depth, &p);
    assert!(
        (risk.p_dc - want_p).abs() <= 1e-6,
        "node p(DC) {} vs predict {want_p}",
        risk.p_dc
    );
    let threshold = model.config().threshold;
    assert_eq!(risk.damaging_collision, want_p as f64 >= threshold);
    assert_eq!(risk.threshold, threshold as f32);
    assert_eq!(risk.header.frame_id, "camera_color_optical_frame");
    assert_eq!(
        (
            risk.roi.x_offset,
            risk.roi.y_offset,
            risk.roi.width,
            risk.roi.height
        ),
        (p.roi.x, p.roi.y, p.roi.w, p.roi.h)
    );
    for (got, want) in [(att_r, want_att_r), (att_d, want_att_d)] {
        let s = size as u32;
        assert_eq!(
            (got.encoding.as_str(), got.width, got.height),
            ("mono8", s, s)
        );
        assert_eq!(got.data.len(), size * size);
        for (byte, v) in got.data.iter().zip(&want) {
            assert!(
                (*byte as f32 / 255.0 - v.clamp(0.0, 1.0)).abs() <= 0.5 / 255.0 + 1e-6,
                "map byte {byte} vs value {v}"
            );
        }
    }
    assert_eq!(
        (overlay.encoding.as_str(), overlay.data.len()),
        ("rgb8", 3 * size * size)
    );

    // A placing request: the next frame is scored for the new placement.
    let moved = params("8,8,64,56", "0.05,0.2,0.1", 0.9);
    let accepted = wait_for(
        &events,
        "the placing request",
        || camera.request(&moved),
        |e| match e {
            NodeEvent::Request(r) => Some(r),
            _ => None,
        },
    );
    assert_eq!((accepted.roi.x_offset, accepted.camera_height), (8, 0.9));
    let moved_stamp = Time {
        sec: 1_700_000_000,
        nanosec: 900,
    };
    let (rgb, depth) = frame(W, H, moved_stamp, "rgb8");
    let (risk, _) = camera.round_trip(&rgb, &depth, Duration::from_millis(300), DEADLINE);
    let (want_p, _, _) = reference(&model, &rgb, &depth, &moved);
    assert!(
        (risk.p_dc - want_p).abs() <= 1e-6,
        "{} vs {want_p}",
        risk.p_dc
    );
    assert_eq!(
        (risk.roi.x_offset, risk.roi.width, risk.roi.height),
        (8, 64, 56)
    );
    // A bad request is reported with its topic and rule; the placement stays.
    let mut bad = moved;
    bad.camera_height = -1.0;
    let error = wait_for(
        &events,
        "the bad request's report",
        || camera.request(&bad),
        |e| match e {
            NodeEvent::Rejected { topic, error } if topic.ends_with("/request") => Some(error),
            _ => None,
        },
    );
    assert!(error.contains("camera height -1"), "{error}");
    let again = Time {
        sec: 1_700_000_000,
        nanosec: 901,
    };
    let (rgb, depth) = frame(W, H, again, "rgb8");
    let (risk, _) = camera.round_trip(&rgb, &depth, Duration::from_millis(300), DEADLINE);
    assert_eq!(
        (risk.roi.x_offset, risk.roi.width),
        (8, 64),
        "the bad request changed it"
    );

    // An encoding the node does not read: reported with the topic and the encoding.
    let bad_stamp = Time {
        sec: 1_700_000_001,
        nanosec: 0,
    };
    let (bad_rgb, bad_depth) = frame(W, H, bad_stamp, "yuv422");
    let (topic, error) = wait_for(
        &events,
        "the yuv422 frame's report",
        || camera.publish(&bad_rgb, &bad_depth),
        |e| match e {
            NodeEvent::Rejected { topic, error } if error.contains("yuv422") => {
                Some((topic, error))
            }
            _ => None,
        },
    );
    assert!(error.contains("rgb8"), "{error}");
    assert!(topic == topics.rgb || topic == topics.depth, "{topic}");
    while let Ok(Some((answer, _))) = camera.risk.take() {
        assert_ne!(
            answer.header.stamp, bad_stamp,
            "a frame that cannot be read got an answer"
        );
    }

    stop.store(true, Ordering::Relaxed);
    server.join().expect("the node thread ended cleanly");
}
