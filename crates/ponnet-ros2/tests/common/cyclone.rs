//! The Cyclone DDS side of the interop and load tests and the Cyclone latency bench: the
//! peer (`tests/cyclone/peer.py`) found and run on a scenario, the node's binary as a
//! process, the frames as files, and what the node's log says about its answers.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use burn::tensor::Device;
use ponnet_model::{PonNet, Preset};
use ponnet_ros2::Topics;
use serde_json::{Value, json};

use super::intrinsics;

/// The peer script.
pub const PEER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/cyclone/peer.py");
/// The `.msg` files the peer builds its `ponnet_msgs` types from.
pub const MSG_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/ponnet_msgs/msg");

/// The Python that imports `cyclonedds`, or `None` (with the reason on stderr) where it is
/// missing and not required.
pub fn dds_python() -> Option<PathBuf> {
    let python = std::env::var_os("PONNET_DDS_PYTHON").map_or("python3".into(), PathBuf::from);
    let ok = Command::new(&python)
        .args(["-c", "import cyclonedds.domain"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if ok {
        return Some(python);
    }
    let why = format!(
        "{} cannot import cyclonedds (pip install cyclonedds==11.0.1 into a venv and set \
         PONNET_DDS_PYTHON to its python)",
        python.display()
    );
    assert!(
        std::env::var_os("PONNET_REQUIRE_CYCLONEDDS").is_none(),
        "PONNET_REQUIRE_CYCLONEDDS is set but {why}"
    );
    eprintln!("skipped: {why}");
    None
}

/// A PonNet of `preset` (random weights) saved as a checkpoint in `dir`, and the model as
/// the node loads it.
pub fn checkpoint(dir: &Path, preset: Preset) -> (PathBuf, PonNet) {
    let device = Device::flex();
    let path = dir.join(format!("{preset}.safetensors"));
    let model = preset.config().init(&device);
    model.save_reference(&path).unwrap();
    let loaded = PonNet::from_checkpoint(&path, None, &device).unwrap();
    (path, loaded)
}

/// The `ponnet-ros2` binary serving `topics` in `domain`, its stderr in `log`; killed on drop.
pub struct NodeProcess {
    child: Child,
    log: PathBuf,
}

impl NodeProcess {
    /// Starts the binary with `args`.
    pub fn start(args: &[String], log: PathBuf) -> Self {
        let child = Command::new(env!("CARGO_BIN_EXE_ponnet-ros2"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("starting target/…/ponnet-ros2");
        Self { child, log }
    }

    /// The node's stderr so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits (up to `limit`) until the node has loaded its model and joined its domain (its
    /// start line is in the log): what it holds then is its idle memory. Panics with the
    /// log if it exits or the limit passes first.
    pub fn wait_started(&mut self, limit: Duration) {
        let t0 = Instant::now();
        while !self.log().contains("ponnet-ros2: node /") {
            self.assert_running();
            assert!(
                t0.elapsed() < limit,
                "the node did not start within {limit:?}:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The node's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Panics with the log if the node has exited.
    pub fn assert_running(&mut self) {
        if let Ok(Some(status)) = self.child.try_wait() {
            panic!("the node exited ({status}):\n{}", self.log());
        }
    }
}

impl Drop for NodeProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The test frame: RGB bytes (rgb8) and depth in metres, as `common::frame` makes them.
pub fn frame_data(width: u32, height: u32) -> (Vec<u8>, Vec<f32>) {
    let (rgb, depth) = super::frame(width, height, Default::default(), "rgb8");
    let metres = depth
        .data
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]) as f32 * 0.001)
        .collect();
    (rgb.data, metres)
}

/// Resident memory of process `pid` now, in MiB, from /proc (Linux).
pub fn rss_mib(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Image files of the frames the peer sends, in `dir`, and their descriptions.
pub struct Images {
    /// Where the files go.
    pub dir: PathBuf,
}

impl Images {
    /// Writes `data` as `name` and describes it as an image of `encoding`.
    pub fn image(&self, name: &str, encoding: &str, width: u32, height: u32, data: &[u8]) -> Value {
        std::fs::write(self.dir.join(name), data).unwrap();
        let step = (data.len() as u32)
            .checked_div(height)
            .map_or(0, |s| s.max(width));
        json!({"file": name, "encoding": encoding, "width": width, "height": height, "step": step})
    }
}

pub fn rgb8_to_bgr8(rgb: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3)
        .flat_map(|p| [p[2], p[1], p[0]])
        .collect()
}

pub fn depth_16uc1(metres: &[f32]) -> Vec<u8> {
    metres
        .iter()
        .flat_map(|m| ((m * 1000.0).round() as u16).to_le_bytes())
        .collect()
}

pub fn depth_32fc1(metres: &[f32]) -> Vec<u8> {
    metres.iter().flat_map(|m| m.to_le_bytes()).collect()
}

/// The peer's scenario: domain, ROS topic names, camera info and steps.
pub fn scenario(domain: u16, topics: &Topics, (w, h): (u32, u32), steps: Vec<Value>) -> Value {
    let k = intrinsics(w, h);
    let (fx, fy, cx, cy) = (k.fx as f64, k.fy as f64, k.cx as f64, k.cy as f64);
    json!({
        "domain": domain,
        "msg_dir": MSG_DIR,
        "discovery_timeout_s": 30,
        "topics": {
            "rgb": topics.rgb, "depth": topics.depth, "camera_info": topics.camera_info,
            "request": topics.output("request"),
            "collision_risk": topics.output("collision_risk"),
            "attention_rgb": topics.output("attention_rgb"),
            "attention_depth": topics.output("attention_depth"),
        },
        "camera_info": {"width": w, "height": h, "k": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]},
        "steps": steps,
    })
}

/// Runs the peer on `scenario` in `dir` (bounded by `limit`) and returns its results.
pub fn run_peer(python: &Path, dir: &Path, scenario: &Value, limit: Duration) -> Value {
    let (input, output) = (dir.join("scenario.json"), dir.join("results.json"));
    std::fs::write(&input, serde_json::to_vec_pretty(scenario).unwrap()).unwrap();
    let mut child = Command::new(python)
        .arg(PEER)
        .arg(&input)
        .arg(&output)
        .spawn()
        .expect("starting the Cyclone DDS peer");
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("the Cyclone DDS peer ran past {limit:?}");
        }
        // Both sides stay off multicast while they talk (the peer is configured so).
        if let Some(e) = super::multicast_off_lo() {
            let _ = child.kill();
            panic!("{e}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "the Cyclone DDS peer failed: {status}");
    serde_json::from_slice(&std::fs::read(&output).unwrap()).unwrap()
}

/// The result of the step called `name`.
pub fn step<'a>(results: &'a Value, name: &str) -> &'a Value {
    results["steps"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap_or_else(|| panic!("no result for step {name}: {results}"))
}

pub fn frame_step(name: &str, sec: i32, rgb: &Value, depth: &Value, expect_answer: bool) -> Value {
    json!({"op": "frame", "name": name, "stamp": [sec, 7], "rgb": rgb, "depth": depth,
           "expect_answer": expect_answer, "resend_ms": 300, "timeout_s": 30, "quiet_s": 1.5})
}

/// [`run_peer`], with the resident memory of process `pid` sampled every 100 ms while the
/// peer runs: the results and the samples (MiB).
pub fn run_peer_sampling_rss(
    python: &Path,
    dir: &Path,
    scenario: &Value,
    limit: Duration,
    pid: u32,
) -> (Value, Vec<f64>) {
    use std::sync::atomic::{AtomicBool, Ordering};
    /// Stops the sampler however the peer's run ends (a panic included).
    struct Stop<'a>(&'a AtomicBool);
    impl Drop for Stop<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Relaxed);
        }
    }
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        let sampler = s.spawn(|| {
            let mut samples = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                samples.extend(rss_mib(pid));
                std::thread::sleep(Duration::from_millis(100));
            }
            samples
        });
        let results = {
            let _stop = Stop(&stop);
            run_peer(python, dir, scenario, limit)
        };
        (results, sampler.join().unwrap())
    })
}

/// A `stream` step: frames at `hz` for `seconds`, or with `hz` 0 a burst of `count` frames
/// as fast as the writers go; stamps as a camera's (1/`hz` apart; 1 ms apart in a burst,
/// as a replayed bag).
pub fn stream_step(
    name: &str,
    sec: i32,
    rgb: &Value,
    depth: &Value,
    hz: u32,
    seconds: u32,
    count: u32,
) -> Value {
    let period_ns = 1_000_000_000u32.checked_div(hz).unwrap_or(1_000_000);
    json!({"op": "stream", "name": name, "stamp": [sec, 0], "rgb": rgb, "depth": depth,
           "hz": hz, "seconds": seconds, "count": count, "period_ns": period_ns, "drain_s": 3})
}

/// Nanoseconds of a `[sec, nanosec]` stamp.
pub fn stamp_ns(stamp: &Value) -> i64 {
    stamp[0].as_i64().unwrap() * 1_000_000_000 + stamp[1].as_i64().unwrap()
}

/// The `(x ms` processing times and `; n stale pairs dropped` counts of the node's log lines
/// for answers with stamps in `from..to` (nanoseconds).
pub fn answered_lines(log: &str, from: i64, to: i64) -> (Vec<f64>, usize) {
    let (mut ms, mut dropped) = (Vec::new(), 0);
    for line in log.lines().filter(|l| l.contains(": p(DC) = ")) {
        let Some((sec, rest)) = line.split_once('.') else {
            continue;
        };
        let nanosec = rest.split(':').next().unwrap_or("");
        let (Ok(sec), Ok(nanosec)) = (sec.parse::<i64>(), nanosec.parse::<i64>()) else {
            continue;
        };
        if !(from..to).contains(&(sec * 1_000_000_000 + nanosec)) {
            continue;
        }
        let inside = line
            .rsplit_once('(')
            .map(|(_, r)| r.trim_end_matches(')'))
            .unwrap_or("");
        let mut parts = inside.split("; ");
        if let Some(t) = parts.next().and_then(|t| t.strip_suffix(" ms")) {
            ms.push(t.parse().unwrap());
        }
        if let Some(n) = parts
            .next()
            .and_then(|d| d.strip_suffix(" stale pairs dropped"))
        {
            dropped += n.parse::<usize>().unwrap();
        }
    }
    (ms, dropped)
}

/// The `q` quantile of `values` (nearest rank); NaN for none.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n => v[((n - 1) as f64 * q).round() as usize],
    }
}
