//! The node (the `ponnet-ros2` binary) against an independent DDS stack: a camera driver
//! and a planner on Eclipse Cyclone DDS (`tests/cyclone/peer.py`, its Python binding), with
//! ROS 2's topic and type names, XCDR1 and QoS, on the loopback interface only (no
//! multicast group joined while they talk: checked in /proc/net/igmp).
//!
//! - `interop_with_cyclone_dds`: discovery, the answer's stamp, p(DC) equal to the library's
//!   `predict` on the same frame for `rgb8`/`bgr8` × `16UC1`/`32FC1`, both maps `mono8` at
//!   the model's size, a request re-targeting the next answer, and every bad message
//!   (unsupported encoding, a header that lies about the size, a depth of another size, a
//!   negative size in a request) reported in the node's log and unanswered while the node
//!   keeps answering.
//! - `load_from_a_cyclone_camera`: 30 Hz for a minute, then a burst as fast as the writers
//!   go: the node answers the newest pair, drops and counts the stale ones, its memory stays
//!   bounded, and the answer latency stays within one inference plus a bound.
//!
//! The peer needs Python with `cyclonedds` (`PONNET_DDS_PYTHON`, else `python3`). Without
//! it the tests say so and pass — unless `PONNET_REQUIRE_CYCLONEDDS` is set, as `.ci/run`
//! sets it (and installs the binding): there they fail.

mod common;

use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

use burn::tensor::Device;
use ponnet_data::{DepthFrame, Frame, RgbFrame, live_input, map_values};
use ponnet_model::{PonNet, Preset};
use ponnet_ros2::{PlacingParams, Topics};
use serde_json::{Value, json};

use common::cyclone::{
    Images, NodeProcess, answered_lines, checkpoint, dds_python, depth_16uc1, depth_32fc1,
    frame_data, frame_step, quantile, rgb8_to_bgr8, rss_mib, run_peer, run_peer_sampling_rss,
    scenario, stamp_ns, step, stream_step,
};
use common::{intrinsics, params, scope};

const W: u32 = 96;
const H: u32 = 72;
const ROI: &str = "24,16,48,48";
const TARGET: &str = "0.07,0.12,0.07";
const CAMERA_HEIGHT: f32 = 1.1;

/// One Cyclone test at a time: the load test's latency must not share the two cores.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The node's command line: flags for the checkpoint, loopback DDS in `domain` and
/// `topics`, and the placement (`ROI`, `TARGET`, `CAMERA_HEIGHT`) as ROS parameters.
fn node_args(checkpoint: &Path, domain: u16, topics: &Topics) -> Vec<String> {
    let flags = [
        ("--checkpoint", checkpoint.display().to_string()),
        ("--network", "loopback".into()),
        ("--domain-id", domain.to_string()),
        ("--rgb-topic", topics.rgb.clone()),
        ("--depth-topic", topics.depth.clone()),
        ("--camera-info-topic", topics.camera_info.clone()),
        ("--output-prefix", topics.output_prefix.clone()),
    ];
    let mut args: Vec<String> = flags
        .into_iter()
        .flat_map(|(k, v)| [k.to_string(), v])
        .collect();
    args.push("--ros-args".into());
    for param in [
        format!("roi:=[{ROI}]"),
        format!("target:=[{TARGET}]"),
        format!("camera_height:={CAMERA_HEIGHT}"),
    ] {
        args.extend(["-p".to_string(), param]);
    }
    args.extend(["-r".into(), "__node:=ponnet_cyclone".into()]);
    args
}

/// The same configuration as a ROS 2 parameters file in `dir`: `--ros-args --params-file`.
fn params_file_args(dir: &Path, checkpoint: &Path, domain: u16, topics: &Topics) -> Vec<String> {
    let path = dir.join("ponnet.yaml");
    let yaml = format!(
        "/**:\n  ros__parameters:\n    network: loopback\n    domain_id: {domain}\n\
         ponnet:\n  ros__parameters:\n    checkpoint: {}\n    roi: [{ROI}]\n\
         \x20   target: [{TARGET}]\n    camera_height: {CAMERA_HEIGHT}\n    rgb_topic: {}\n\
         \x20   depth_topic: {}\n    camera_info_topic: {}\n    output_prefix: {}\n",
        checkpoint.display(),
        topics.rgb,
        topics.depth,
        topics.camera_info,
        topics.output_prefix
    );
    std::fs::write(&path, yaml).unwrap();
    ["--ros-args", "--params-file", path.to_str().unwrap()]
        .map(str::to_string)
        .to_vec()
}

/// The library's `predict` on the frame: p(DC) and the two maps.
fn reference(model: &PonNet, rgb: &[u8], depth: &[f32], p: &PlacingParams) -> (f32, usize) {
    let device = Device::flex();
    let rgb = RgbFrame::new(W, H, rgb.to_vec()).unwrap();
    let depth = DepthFrame::new(W, H, depth.to_vec()).unwrap();
    let frame = Frame {
        rgb: &rgb,
        depth: &depth,
        intrinsics: intrinsics(W, H),
        roi: p.roi,
        target: p.target,
        camera_height: p.camera_height,
    };
    let size = model.config().input_size;
    let input = live_input(&frame, size, &device).unwrap();
    let out = model.clone().into_inference().predict(input);
    assert!(map_values(out.att_r).is_some() && map_values(out.att_d).is_some());
    (out.p_dc.into_scalar(), size)
}

/// Checks an answered frame step: the stamp, p(DC) against `want`, the ROI, both maps.
fn check_answer(result: &Value, sec: i32, want: f32, roi: [u32; 4], size: usize, threshold: f64) {
    let name = &result["name"];
    let answer = &result["answer"];
    assert!(answer.is_object(), "{name}: no answer: {result}");
    assert_eq!(
        answer["stamp"],
        json!([sec, 7]),
        "{name}: the answer's stamp"
    );
    assert_eq!(answer["frame_id"], "camera_color_optical_frame", "{name}");
    let p = answer["p_dc"].as_f64().unwrap() as f32;
    assert!(
        (p - want).abs() <= 1e-6,
        "{name}: node p(DC) {p} vs predict {want}"
    );
    assert_eq!(answer["damaging_collision"], json!(p as f64 >= threshold));
    assert_eq!(answer["roi"], json!(roi), "{name}: the scored ROI");
    for leaf in ["attention_rgb", "attention_depth"] {
        let map = &result["maps"][leaf];
        assert_eq!(map["encoding"], "mono8", "{name}: {leaf}: {map}");
        assert_eq!(
            (map["width"].as_u64(), map["height"].as_u64()),
            (Some(size as u64), Some(size as u64))
        );
        assert_eq!(
            map["len"].as_u64(),
            Some((size * size) as u64),
            "{name}: {leaf}"
        );
    }
}

#[test]
fn interop_with_cyclone_dds() {
    let Some(python) = dds_python() else { return };
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let (ckpt, model) = checkpoint(dir.path(), Preset::Tiny);
    let (domain, topics) = scope("cyclone");
    let mut node = NodeProcess::start(
        &node_args(&ckpt, domain, &topics),
        dir.path().join("node.log"),
    );

    let (rgb, depth) = frame_data(W, H);
    let files = Images {
        dir: dir.path().to_path_buf(),
    };
    let rgb8 = files.image("rgb8.bin", "rgb8", W, H, &rgb);
    let bgr8 = files.image("bgr8.bin", "bgr8", W, H, &rgb8_to_bgr8(&rgb));
    let mm = files.image("16uc1.bin", "16UC1", W, H, &depth_16uc1(&depth));
    let metres = files.image("32fc1.bin", "32FC1", W, H, &depth_32fc1(&depth));
    let yuv = files.image("yuv.bin", "yuv422", W, H, &vec![0u8; (W * H * 2) as usize]);
    let liar = files.image("liar.bin", "rgb8", 100_000, 100_000, &[0u8; 12]);
    let small = files.image(
        "small.bin",
        "16UC1",
        W / 2,
        H / 2,
        &vec![0u8; (W * H / 2) as usize],
    );
    let moved = params("8,8,64,56", "0.05,0.2,0.1", 0.9);
    let request = |name: &str, target: [f32; 3]| {
        json!({"op": "request", "name": name, "roi": [8, 8, 64, 56], "target": target,
               "camera_height": moved.camera_height})
    };
    let steps = vec![
        frame_step("rgb8+16UC1", 100, &rgb8, &mm, true),
        frame_step("bgr8+32FC1", 101, &bgr8, &metres, true),
        request("request", [moved.target.w, moved.target.h, moved.target.l]),
        frame_step("re-targeted", 102, &rgb8, &mm, true),
        frame_step("yuv422", 103, &yuv, &mm, false),
        frame_step("lying header", 104, &liar, &mm, false),
        frame_step("depth of another size", 105, &rgb8, &small, false),
        request("negative size", [-0.05, moved.target.h, moved.target.l]),
        frame_step("after the bad ones", 106, &bgr8, &mm, true),
    ];
    let results = run_peer(
        &python,
        dir.path(),
        &scenario(domain, &topics, (W, H), steps),
        Duration::from_secs(240),
    );
    node.assert_running();
    let log = node.log();
    let discovery = results["discovery_s"].as_f64();
    assert!(
        discovery.is_some_and(|s| s < 30.0),
        "no discovery within 30 s:\n{log}"
    );
    eprintln!(
        "Cyclone DDS ↔ ponnet-ros2 discovery: {:.2} s",
        discovery.unwrap()
    );

    // Configured by ROS parameters and a node-name remapping.
    let started = format!("node /ponnet_cyclone in domain {domain} (Loopback network)");
    assert!(log.contains(&started), "{log}");
    let threshold = model.config().threshold;
    let (want, size) = reference(&model, &rgb, &depth, &params(ROI, TARGET, CAMERA_HEIGHT));
    let (want_moved, _) = reference(&model, &rgb, &depth, &moved);
    check_answer(
        step(&results, "rgb8+16UC1"),
        100,
        want,
        [24, 16, 48, 48],
        size,
        threshold,
    );
    check_answer(
        step(&results, "bgr8+32FC1"),
        101,
        want,
        [24, 16, 48, 48],
        size,
        threshold,
    );
    assert_eq!(
        step(&results, "request")["acked"],
        true,
        "the planner's request was not acknowledged"
    );
    check_answer(
        step(&results, "re-targeted"),
        102,
        want_moved,
        [8, 8, 64, 56],
        size,
        threshold,
    );
    // The bad ones: no answer, and a line in the node's log naming the rule.
    for (name, said) in [
        (
            "yuv422",
            format!(
                "{}: RGB image: encoding \"yuv422\" is not supported",
                topics.rgb
            ),
        ),
        (
            "lying header",
            format!(
                "{}: RGB image (100000x100000, step 100000, 12 bytes)",
                topics.rgb
            ),
        ),
        (
            "depth of another size",
            format!(
                "{}: frame 105000000007 ns: depth is (48, 36) but RGB is (96, 72)",
                topics.depth
            ),
        ),
    ] {
        let result = step(&results, name);
        assert!(result["answer"].is_null(), "{name} got an answer: {result}");
        assert!(
            log.contains(&said),
            "the log does not report {name} ({said:?}):\n{log}"
        );
    }
    let said = format!("{}: target width -0.05 m", topics.output("request"));
    assert!(
        log.contains(&said),
        "the negative size is not reported ({said:?}):\n{log}"
    );
    // Still answering, for the placement of the good request.
    check_answer(
        step(&results, "after the bad ones"),
        106,
        want_moved,
        [8, 8, 64, 56],
        size,
        threshold,
    );
}

#[test]
fn load_from_a_cyclone_camera() {
    let Some(python) = dds_python() else { return };
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let (ckpt, _) = checkpoint(dir.path(), Preset::Tiny);
    let (domain, topics) = scope("cyclone_load");
    let mut node = NodeProcess::start(
        &params_file_args(dir.path(), &ckpt, domain, &topics),
        dir.path().join("node.log"),
    );
    let (rgb, depth) = frame_data(W, H);
    let files = Images {
        dir: dir.path().to_path_buf(),
    };
    let rgb8 = files.image("rgb8.bin", "rgb8", W, H, &rgb);
    let mm = files.image("16uc1.bin", "16UC1", W, H, &depth_16uc1(&depth));
    let steps = vec![
        frame_step("warm-up", 200, &rgb8, &mm, true),
        stream_step("30 Hz", 1000, &rgb8, &mm, 30, 60, 0),
        stream_step("burst", 2000, &rgb8, &mm, 0, 0, 500),
        frame_step("after the burst", 3000, &rgb8, &mm, true),
    ];
    // Idle is the started node's memory: under load, loading the model may take over a second.
    node.wait_started(Duration::from_secs(60));
    std::thread::sleep(Duration::from_secs(1));
    let idle = rss_mib(node.pid()).expect("the node's /proc status");
    let (results, rss) = run_peer_sampling_rss(
        &python,
        dir.path(),
        &scenario(domain, &topics, (W, H), steps),
        Duration::from_secs(300),
        node.pid(),
    );
    node.assert_running();
    let log = node.log();
    assert!(results["discovery_s"].is_number(), "no discovery:\n{log}");
    // Configured by the parameters file: the /** section's network and domain, the node's
    // own section's topics.
    let started = format!(
        "node /ponnet in domain {domain} (Loopback network): {}",
        topics.rgb
    );
    assert!(log.contains(&started), "{log}");

    // 30 Hz: (almost) every frame answered, each within one inference plus a bound.
    let at_30 = step(&results, "30 Hz");
    let sent = at_30["sent"].as_array().unwrap().len();
    let latency: Vec<f64> = serde_json::from_value(at_30["latency_ms"].clone()).unwrap();
    let (inference, dropped_30) = answered_lines(&log, 1_000_000_000_000, 2_000_000_000_000);
    assert!(
        sent >= 1700,
        "the camera sent {sent} frames in 60 s at 30 Hz"
    );
    // Frames that come while the node infers are stale and dropped: most are answered, and
    // the answers keep up to the end (no backlog: the last frames are answered).
    assert!(
        latency.len() * 2 >= sent,
        "{} of {sent} frames answered at 30 Hz",
        latency.len()
    );
    let last_sent = stamp_ns(&at_30["sent"][sent - 1]);
    let last_answered = at_30["answered"].as_array().unwrap().last().map(stamp_ns);
    assert!(
        last_answered.is_some_and(|s| s + 200_000_000 >= last_sent),
        "the last 0.2 s of the 30 Hz stream got no answer: a backlog"
    );
    let (p50, p99, worst) = (
        quantile(&latency, 0.5),
        quantile(&latency, 0.99),
        quantile(&latency, 1.0),
    );
    let (inf50, inf99) = (quantile(&inference, 0.5), quantile(&inference, 0.99));
    eprintln!(
        "30 Hz for {:.0} s: {sent} sent, {} answered, {dropped_30} stale pairs dropped; \
         latency p50 {p50:.1} ms, p99 {p99:.1} ms, max {worst:.1} ms; node processing p50 \
         {inf50:.1} ms, p99 {inf99:.1} ms",
        at_30["send_s"].as_f64().unwrap(),
        latency.len()
    );
    assert!(
        p99 <= inf99 + 50.0,
        "p99 latency {p99:.1} ms vs processing p99 {inf99:.1} ms + 50 ms"
    );

    // The burst: the newest pair the node holds answered, the stale ones dropped and counted.
    let burst = step(&results, "burst");
    let sent: Vec<Value> = serde_json::from_value(burst["sent"].clone()).unwrap();
    let answered: Vec<Value> = serde_json::from_value(burst["answered"].clone()).unwrap();
    let (_, dropped) = answered_lines(&log, 2_000_000_000_000, 3_000_000_000_000);
    // No backlog: the last answer comes within about one inference of the burst's end.
    // (Which frames reach the node is best effort's choice: a full socket buffer loses
    // any of them, the last ones included, so the newest answer's stamp is not checked.)
    let answered_s: Vec<f64> = serde_json::from_value(burst["answered_s"].clone()).unwrap();
    assert!(!answered_s.is_empty(), "no frame of the burst was answered");
    let last_s = answered_s.iter().copied().fold(f64::NAN, f64::max);
    let send_s = burst["send_s"].as_f64().unwrap();
    let after_ms = (last_s - send_s) * 1000.0;
    eprintln!(
        "burst: {} frames in {send_s:.2} s, {} answered (the last {after_ms:.0} ms after the \
         last frame), {dropped} stale pairs dropped by the node, {} lost before it (DDS \
         keep-last)",
        sent.len(),
        answered.len(),
        sent.len() - answered.len() - dropped
    );
    assert!(
        after_ms <= 2.0 * inf99 + 150.0,
        "the burst's last answer came {after_ms:.0} ms after its last frame (processing \
         p99 {inf99:.1} ms): a backlog"
    );
    assert!(
        dropped > 0 && answered.len() < sent.len(),
        "nothing was dropped in the burst"
    );
    let peak = rss.iter().copied().fold(idle, f64::max);
    eprintln!(
        "node memory: {idle:.0} MiB idle, peak {peak:.0} MiB, last {:.0} MiB",
        rss.last().unwrap_or(&idle)
    );
    assert!(
        peak <= idle + 256.0,
        "the node's memory grew from {idle:.0} to {peak:.0} MiB"
    );
    assert!(
        step(&results, "after the burst")["answer"].is_object(),
        "no answer after the burst"
    );
}
