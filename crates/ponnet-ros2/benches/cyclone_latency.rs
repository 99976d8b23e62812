//! The node's latency over Eclipse Cyclone DDS at 640×480 with the paper's PonNet (224²,
//! random weights: the speed does not depend on them), beside `latency`'s RustDDS figures:
//! the `ponnet-ros2` binary serves a camera driver on Cyclone DDS (`tests/cyclone/peer.py`,
//! loopback only), which
//! - sends frames one at a time, each when the previous one's answer arrived: the round
//!   trip from publishing the frame to receiving its `CollisionRisk`;
//! - streams at 30 Hz for 30 s: answer latency, answers, stale pairs dropped, peak memory.
//!
//! `PONNET_DDS_PYTHON=/path/to/venv/bin/python cargo bench --workspace --bench cyclone_latency`
//! (a Python with `cyclonedds`; `.ci/run` makes one in /var/tmp/ponnet-dds).

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Duration;

use ponnet_model::Preset;
use serde_json::Value;

use common::cyclone::{
    Images, NodeProcess, answered_lines, checkpoint, dds_python, depth_16uc1, frame_data,
    frame_step, quantile, rss_mib, run_peer_sampling_rss, scenario, step, stream_step,
};
use common::scope;

const W: u32 = 640;
const H: u32 = 480;
const ROUND_TRIPS: i32 = 20;

fn main() {
    let Some(python) = dds_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (ckpt, _) = checkpoint(dir.path(), Preset::PonNet);
    let (domain, topics) = scope("cyclone_bench");
    let flags = [
        ("--checkpoint", ckpt.display().to_string()),
        ("--network", "loopback".into()),
        ("--domain-id", domain.to_string()),
        ("--rgb-topic", topics.rgb.clone()),
        ("--depth-topic", topics.depth.clone()),
        ("--camera-info-topic", topics.camera_info.clone()),
        ("--output-prefix", topics.output_prefix.clone()),
        ("--roi", "240,200,160,160".into()),
        ("--target", "0.07,0.12,0.07".into()),
        ("--camera-height", "1.1".into()),
    ];
    let args: Vec<String> = flags
        .into_iter()
        .flat_map(|(k, v)| [k.to_string(), v])
        .collect();
    let mut node = NodeProcess::start(&args, dir.path().join("node.log"));
    let (rgb, depth) = frame_data(W, H);
    let files = Images {
        dir: dir.path().to_path_buf(),
    };
    let rgb8 = files.image("rgb8.bin", "rgb8", W, H, &rgb);
    let mm = files.image("16uc1.bin", "16UC1", W, H, &depth_16uc1(&depth));
    let mut steps: Vec<Value> = (0..=ROUND_TRIPS)
        .map(|i| frame_step(&format!("one {i}"), 100 + i, &rgb8, &mm, true))
        .collect();
    steps.push(stream_step("30 Hz", 1000, &rgb8, &mm, 30, 30, 0));
    node.wait_started(Duration::from_secs(60));
    std::thread::sleep(Duration::from_secs(1));
    let idle = rss_mib(node.pid()).unwrap_or(f64::NAN);
    let (results, rss) = run_peer_sampling_rss(
        &python,
        dir.path(),
        &scenario(domain, &topics, (W, H), steps),
        Duration::from_secs(300),
        node.pid(),
    );
    let peak = rss.into_iter().fold(idle, f64::max);
    report(&results, &node.log(), idle, peak);
}

fn report(results: &Value, log: &str, idle: f64, peak: f64) {
    // Round trips of frames sent once (the first, warming up, is left out).
    let trips: Vec<f64> = (1..=ROUND_TRIPS)
        .map(|i| step(results, &format!("one {i}")))
        .filter(|r| r["sent"] == 1)
        .filter_map(|r| r["round_trip_ms"].as_f64())
        .collect();
    let (processing, _) = answered_lines(log, 101_000_000_000, 1_000_000_000_000);
    println!(
        "Cyclone DDS discovery: {:.2} s",
        results["discovery_s"].as_f64().unwrap_or(f64::NAN)
    );
    println!(
        "one frame at a time ({} frames): round trip p50 {:.1} ms (min {:.1}, max {:.1}); node processing p50 {:.1} ms",
        trips.len(),
        quantile(&trips, 0.5),
        quantile(&trips, 0.0),
        quantile(&trips, 1.0),
        quantile(&processing, 0.5)
    );
    let stream = step(results, "30 Hz");
    let latency: Vec<f64> = serde_json::from_value(stream["latency_ms"].clone()).unwrap();
    let sent = stream["sent"].as_array().map_or(0, Vec::len);
    let (processing, dropped) = answered_lines(log, 1_000_000_000_000, 2_000_000_000_000);
    println!(
        "30 Hz for 30 s: {sent} frames sent, {} answered, {dropped} stale pairs dropped by the node; \
         latency p50 {:.1} ms, p95 {:.1} ms, max {:.1} ms; node processing p50 {:.1} ms",
        latency.len(),
        quantile(&latency, 0.5),
        quantile(&latency, 0.95),
        quantile(&latency, 1.0),
        quantile(&processing, 0.5)
    );
    println!("node memory: {idle:.0} MiB idle, peak {peak:.0} MiB");
}
