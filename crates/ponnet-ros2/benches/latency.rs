//! The node's latency at 640×480 on Flex with the paper's PonNet (224², BatchNorm folded,
//! random weights: the speed does not depend on them):
//! - `process`: image messages → decode → preprocess → forward → answer messages;
//! - `loopback_round_trip`: a camera participant publishes the RGB and depth images over
//!   loopback DDS and waits for the answer with their stamp: DDS delivery and
//!   deserialisation, the node's whole path, publishing the maps and the risk, delivery back.
//!
//! `cargo bench --workspace --bench latency` (2 cores: `RAYON_NUM_THREADS=2`).

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use burn::tensor::Device;
use criterion::{Criterion, criterion_group, criterion_main};
use ponnet_model::Preset;
use ponnet_ros2::{InputQos, Network, RiskNode, RosRiskNode, Time};

use common::{Camera, camera_info, frame, params, scope};

const W: u32 = 640;
const H: u32 = 480;

fn risk_node(device: &Device) -> RiskNode {
    let model = Preset::PonNet.config().init(device).into_inference();
    let mut node = RiskNode::new(
        model,
        Some(params("240,200,160,160", "0.07,0.12,0.07", 1.1)),
        5_000_000,
        false,
        device,
    )
    .unwrap();
    node.on_camera_info(camera_info(W, H));
    node
}

fn latency(c: &mut Criterion) {
    let device = Device::flex();
    let mut group = c.benchmark_group("ros2_node_640x480_ponnet_224");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));

    let node = risk_node(&device);
    let (rgb, depth) = frame(W, H, Time::default(), "rgb8");
    group.bench_function("process", |b| {
        b.iter(|| node.process(&rgb, &depth).unwrap())
    });

    // The node over loopback DDS, reliable both ways so no frame is lost once matched.
    let (domain, topics) = scope("bench");
    let stop = Arc::new(AtomicBool::new(false));
    let server = {
        let (topics, stop, device) = (topics.clone(), stop.clone(), device.clone());
        std::thread::spawn(move || {
            let context = ponnet_ros2::context(domain, Network::Loopback).unwrap();
            let risk = risk_node(&device);
            let mut node =
                RosRiskNode::new(&context, "ponnet_bench", topics, InputQos::Reliable, risk)
                    .unwrap();
            node.run(&stop, |_| {}).unwrap();
        })
    };
    let context = ponnet_ros2::context(domain, Network::Loopback).unwrap();
    let camera = Camera::new(&context, &topics, camera_info(W, H));
    let (resend, deadline) = (Duration::from_secs(2), Duration::from_secs(60));
    let mut sec = 1;
    let mut round_trip = || {
        sec += 1;
        let (rgb, depth) = frame(W, H, Time { sec, nanosec: 0 }, "rgb8");
        camera.round_trip(&rgb, &depth, resend, deadline).1
    };
    round_trip(); // discovery and warm-up
    group.bench_function("loopback_round_trip", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| round_trip()).sum())
    });
    group.finish();
    stop.store(true, Ordering::Relaxed);
    server.join().unwrap();
}

criterion_group!(benches, latency);
criterion_main!(benches);
