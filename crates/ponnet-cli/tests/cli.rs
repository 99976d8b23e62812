//! The `ponnet` binary end to end.

use std::process::Command;

fn ponnet() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ponnet"))
}

#[test]
fn help_works_for_every_command() {
    for args in [
        vec!["--help"],
        vec!["validate", "--help"],
        vec!["simulate", "--help"],
        vec!["devices", "--help"],
    ] {
        let out = ponnet().args(&args).output().unwrap();
        assert!(out.status.success(), "{args:?}");
        assert!(
            String::from_utf8_lossy(&out.stdout).contains("Usage"),
            "{args:?}"
        );
    }
}

#[test]
fn validate_lists_invalid_samples_and_exits_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("dataset.json"),
        r#"{"format": "ponnet-dataset", "version": 1}"#,
    )
    .unwrap();
    let good_fields = r#""depth_encoding": "png16", "intrinsics": {"fx": 1, "fy": 1, "cx": 0, "cy": 0}, "camera_height": 1, "target": {"w": 0.1, "h": 0.1, "l": 0.1}, "roi": {"x": 0, "y": 0, "w": 2, "h": 2}, "labels": {"any": 0}"#;
    let manifest = format!(
        "{{\"id\": \"a\", \"rgb\": \"nope.png\", \"depth\": \"nope_d.png\", {good_fields}}}\nnot json\n"
    );
    std::fs::write(dir.path().join("manifest.jsonl"), manifest).unwrap();
    let out = ponnet()
        .args(["validate", "--data"])
        .arg(dir.path())
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["total"], 2);
    assert_eq!(report["valid"], 0);
    assert_eq!(report["counts"]["missing file"], 1);
    assert_eq!(report["counts"]["malformed record"], 1);
    let text = report["invalid"].to_string();
    assert!(
        text.contains("nope.png") && text.contains("manifest.jsonl:2"),
        "{text}"
    );

    let out = ponnet()
        .args(["validate", "--data", "/definitely/not/here"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/definitely/not/here"));
}

#[test]
fn simulate_then_validate_a_small_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let out = ponnet()
        .args([
            "simulate",
            "--samples",
            "4",
            "--seed",
            "1",
            "--width",
            "96",
            "--height",
            "72",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("4 samples") && text.contains("samples/s"),
        "{text}"
    );
    let out = ponnet()
        .args(["validate", "--data"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let out = ponnet()
        .args(["simulate", "--shard", "3/2", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// The stdout of a run that must succeed (both streams shown when it did not).
fn ok(out: std::process::Output) -> String {
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// 36 small simulated frames (seed 4) into `data`.
fn simulate_small(data: &std::path::Path) {
    ok(ponnet()
        .args([
            "simulate",
            "--samples",
            "36",
            "--seed",
            "4",
            "--width",
            "96",
            "--height",
            "72",
            "--out",
        ])
        .arg(data)
        .output()
        .unwrap());
}

/// `ponnet predict` on the first frame of `data`, as the dataset records it.
fn predict_first_frame(data: &std::path::Path, checkpoint: &std::path::Path) -> Command {
    let manifest = std::fs::read_to_string(data.join("manifest.jsonl")).unwrap();
    let r: serde_json::Value = serde_json::from_str(manifest.lines().next().unwrap()).unwrap();
    let k = &r["intrinsics"];
    let roi = &r["roi"];
    let t = &r["target"];
    let mut cmd = ponnet();
    cmd.arg("predict")
        .arg("--checkpoint")
        .arg(checkpoint)
        .arg("--rgb")
        .arg(data.join(r["rgb"].as_str().unwrap()))
        .arg("--depth")
        .arg(data.join(r["depth"].as_str().unwrap()))
        .arg("--intrinsics")
        .arg(format!("{},{},{},{}", k["fx"], k["fy"], k["cx"], k["cy"]))
        .arg("--roi")
        .arg(format!(
            "{},{},{},{}",
            roi["x"], roi["y"], roi["w"], roi["h"]
        ))
        .arg("--target")
        .arg(format!("{},{},{}", t["w"], t["h"], t["l"]))
        .arg("--camera-height")
        .arg(r["camera_height"].to_string());
    cmd
}

#[test]
fn train_evaluate_json_and_predict_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let run = dir.path().join("run");
    simulate_small(&data);
    let text = ok(ponnet()
        .args([
            "train", "--preset", "tiny", "--epochs", "1", "--batch", "8", "--data",
        ])
        .arg(&data)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap());
    assert!(text.contains("test accuracy"), "{text}");
    assert!(run.join("report.md").is_file() && run.join("plots/accuracy.png").is_file());

    let json = ok(ponnet()
        .args(["evaluate", "--json", "--data"])
        .arg(&data)
        .arg("--checkpoint")
        .arg(run.join("best.safetensors"))
        .output()
        .unwrap());
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    let cm: u64 = v["confusion"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap())
        .map(|x| x.as_u64().unwrap())
        .sum();
    assert_eq!(cm, v["samples"].as_u64().unwrap());
    assert_eq!(cm, 3, "36 samples → 3 test samples");

    // One frame of the dataset through `predict`.
    let overlays = dir.path().join("overlays");
    let json = ok(predict_first_frame(&data, &run.join("best.safetensors"))
        .arg("--out")
        .arg(&overlays)
        .output()
        .unwrap());
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    let p = v["p_dc"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&p), "{v}");
    assert_eq!(v["decision"], if p >= 0.5 { "DC" } else { "NDC" });
    assert!(
        overlays.join("rgb-attention.png").is_file()
            && overlays.join("depth-attention.png").is_file()
    );

    let out = ponnet()
        .args(["predict", "--checkpoint"])
        .arg(run.join("best.safetensors"))
        .args([
            "--rgb",
            "x.png",
            "--depth",
            "y.png",
            "--intrinsics",
            "1,2",
            "--roi",
            "0,0,1,1",
            "--target",
            "1,1,1",
            "--camera-height",
            "1",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--intrinsics"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The number at `key` of a JSON value printed by `ponnet`.
fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no number '{key}' in {v}"))
}

#[test]
fn train_evaluate_and_predict_on_wgpu_name_the_adapter_and_match_flex() {
    if ponnet_device::testing::wgpu_or_skip("ponnet --device wgpu (CLI)").is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let run = dir.path().join("run");
    simulate_small(&data);
    let out = ponnet()
        .args([
            "train", "--preset", "tiny", "--epochs", "1", "--batch", "8", "--device", "wgpu",
            "--data",
        ])
        .arg(&data)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let text = ok(out);
    assert!(text.contains("test accuracy"), "{text}");
    // The adapter is named at start, and a software rasterizer is called one.
    let line = stderr
        .lines()
        .find(|l| l.starts_with("device: wgpu → wgpu adapter '"))
        .unwrap_or_else(|| panic!("no adapter line in:\n{stderr}"));
    ponnet_device::testing::notice(&format!("ponnet train printed: {line}"));
    if line.contains("software rasterizer") {
        assert!(stderr.contains("warning: wgpu adapter"), "{stderr}");
    }

    // The checkpoint trained on wgpu, evaluated and predicted on wgpu and on Flex.
    let best = run.join("best.safetensors");
    let evaluate = |device: &str| -> serde_json::Value {
        let json = ok(ponnet()
            .args([
                "evaluate", "--json", "--split", "valid", "--device", device, "--data",
            ])
            .arg(&data)
            .arg("--checkpoint")
            .arg(&best)
            .output()
            .unwrap());
        serde_json::from_str(json.trim()).unwrap()
    };
    let (gpu, cpu) = (evaluate("wgpu"), evaluate("flex"));
    assert_eq!(
        gpu["confusion"], cpu["confusion"],
        "wgpu {gpu} vs flex {cpu}"
    );
    assert_eq!(gpu["samples"], cpu["samples"]);
    let (lg, lc) = (number(&gpu, "loss"), number(&cpu, "loss"));
    assert!(
        (lg - lc).abs() <= 1e-3 * lc.abs(),
        "loss: wgpu {lg} vs flex {lc}"
    );

    let predict = |device: &str| -> serde_json::Value {
        let json = ok(predict_first_frame(&data, &best)
            .args(["--device", device])
            .output()
            .unwrap());
        serde_json::from_str(json.trim()).unwrap()
    };
    let (pg, pc) = (
        number(&predict("wgpu"), "p_dc"),
        number(&predict("flex"), "p_dc"),
    );
    assert!((pg - pc).abs() <= 1e-3, "p_dc: wgpu {pg} vs flex {pc}");
    ponnet_device::testing::notice(&format!(
        "CLI: valid loss wgpu {lg} / flex {lc}, p_dc wgpu {pg} / flex {pc}"
    ));
}

#[test]
fn devices_lists_the_choices_and_bad_device_values_are_clear_errors() {
    let text = ok(ponnet().arg("devices").output().unwrap());
    assert!(text.contains("flex") && text.contains("wgpu"), "{text}");
    let adapters = ponnet_device::list_adapters();
    for (i, adapter) in adapters.iter().enumerate() {
        assert!(
            text.contains(&format!("wgpu:{i}")) && text.contains(&adapter.name),
            "{text}"
        );
    }
    // A value that names no device, and an index past the list: errors naming the value.
    let out = ponnet()
        .args([
            "evaluate",
            "--data",
            "x",
            "--checkpoint",
            "y",
            "--device",
            "cuda",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("'cuda'") && stderr.contains("wgpu:N"),
        "{stderr}"
    );
    let past = format!("wgpu:{}", adapters.len());
    let dir = tempfile::tempdir().unwrap();
    let out = ponnet()
        .args(["predict", "--checkpoint", "c", "--rgb", "r", "--depth", "d"])
        .args([
            "--intrinsics",
            "1,1,0,0",
            "--roi",
            "0,0,1,1",
            "--target",
            "1,1,1",
        ])
        .args(["--camera-height", "1", "--device", &past, "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("wgpu adapter {} does not exist", adapters.len())),
        "{stderr}"
    );
}
