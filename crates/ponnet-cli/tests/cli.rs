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
        vec!["ceiling", "--help"],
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
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("2 of 2 samples are invalid"), "{err}");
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

    // A manifest without samples is valid for nothing.
    std::fs::write(dir.path().join("manifest.jsonl"), "").unwrap();
    let out = ponnet()
        .args(["validate", "--data"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("manifest.jsonl") && err.contains("no samples"),
        "{err}"
    );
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
    // A run killed after two samples: the resume's progress counts the two it finds.
    let manifest = dir.path().join("manifest.jsonl");
    let kept: String = std::fs::read_to_string(&manifest)
        .unwrap()
        .lines()
        .take(2)
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&manifest, kept).unwrap();
    let out = ponnet()
        .args(["simulate", "--samples", "4", "--seed", "1", "--width", "96"])
        .args(["--height", "72", "--resume", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && err.contains("simulate: 4/4 (100 %)"),
        "{err}"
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
    // A dataset split at read time cannot grow: more samples would move its test samples.
    let grow = |extra: &[&str]| {
        let mut c = ponnet();
        c.args(["simulate", "--samples", "6", "--seed", "1", "--width", "96"]);
        c.args(["--height", "72", "--grow"]).args(extra);
        c.arg("--out").arg(dir.path()).output().unwrap()
    };
    let out = grow(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--split"), "{err}");
    assert_eq!(
        grow(&["--resume"]).status.code(),
        Some(2),
        "--grow is not --resume"
    );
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

/// The `simulate` options of [`simulate_small`].
const SMALL_SIM: [&str; 8] = [
    "--samples",
    "36",
    "--seed",
    "4",
    "--width",
    "96",
    "--height",
    "72",
];

/// 36 small simulated frames (seed 4) into `data`.
fn simulate_small(data: &std::path::Path) {
    ok(ponnet()
        .arg("simulate")
        .args(SMALL_SIM)
        .arg("--out")
        .arg(data)
        .output()
        .unwrap());
}

#[test]
fn simulate_writes_a_difficulty_report_that_matches_its_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    // One shard of two: no report until the dataset is complete.
    let shard = |i: &str, resume: bool| {
        let mut c = ponnet();
        c.arg("simulate").args(SMALL_SIM).args(["--shard", i]);
        if resume {
            c.arg("--resume");
        }
        let out = c.arg("--out").arg(&data).output().unwrap();
        let log = String::from_utf8_lossy(&out.stderr).into_owned();
        (ok(out), log)
    };
    let (text, _) = shard("0/2", false);
    assert!(!data.join("difficulty.json").exists(), "{text}");
    let (text, log) = shard("1/2", true);
    assert!(text.contains("test accuracy of reference rules"), "{text}");
    // The report's progress counts every frame it reads, and no more than its total.
    let counts: Vec<(u64, u64)> = log
        .lines()
        .filter_map(|l| {
            l.strip_prefix("difficulty: ")?
                .split_once(' ')?
                .0
                .split_once('/')
        })
        .map(|(a, b)| (a.parse().unwrap(), b.parse().unwrap()))
        .collect();
    assert!(counts.last().is_some_and(|(a, b)| a == b), "{log}");
    assert!(counts.iter().all(|(a, b)| a <= b), "{log}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("difficulty.json")).unwrap())
            .unwrap();
    let records: Vec<serde_json::Value> = std::fs::read_to_string(data.join("manifest.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(report["samples"], 36);
    let dc = records.iter().filter(|r| r["labels"]["any"] == 1).count();
    assert!((number(&report, "dc_rate") - dc as f64 / 36.0).abs() < 1e-9);
    let od = records.iter().filter(|r| r["labels"]["od"] == 1).count();
    assert!((report["type_rates"]["OD"].as_f64().unwrap() - od as f64 / 36.0).abs() < 1e-9);
    let dropped: u64 = records
        .iter()
        .flat_map(|r| r["extras"]["rejected"].as_object().unwrap().values())
        .map(|v| v.as_u64().unwrap())
        .sum();
    let reported: u64 = report["rejected"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(dropped, reported);
    let binned: u64 = report["peak_histogram"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["samples"].as_u64().unwrap())
        .sum();
    assert_eq!(binned, 36, "every sample is in one histogram bin");
    let rules = report["rules"].as_array().unwrap();
    for name in [
        "majority class",
        "x_h only",
        "object kinds only",
        "plane baseline",
        "free distance (depth)",
        "oracle: swept path hits an obstacle",
    ] {
        let rule = rules.iter().find(|r| r["rule"] == name).expect(name);
        let a = rule["accuracy"]
            .as_f64()
            .unwrap_or_else(|| panic!("{name}: {rule}"));
        assert!((0.0..=1.0).contains(&a), "{name}: {a}");
    }
    // The same report again from `ponnet difficulty`.
    let again = ok(ponnet()
        .args(["difficulty", "--data"])
        .arg(&data)
        .output()
        .unwrap());
    assert!(again.contains("majority class"), "{again}");
}

/// `ponnet train` of the `tiny` preset for one epoch (batch 8) with `extra` flags.
fn train_tiny(
    data: &std::path::Path,
    run: &std::path::Path,
    extra: &[&str],
) -> std::process::Output {
    ponnet()
        .args([
            "train", "--preset", "tiny", "--epochs", "1", "--batch", "8", "--data",
        ])
        .arg(data)
        .arg("--out")
        .arg(run)
        .args(extra)
        .output()
        .unwrap()
}

/// `ponnet predict` on the first frame of `data`, as the dataset records it.
fn predict_first_frame(data: &std::path::Path, checkpoint: &std::path::Path) -> Command {
    predict_with(data, checkpoint, &[])
}

/// [`predict_first_frame`] with some flags replaced by `overrides` (flag, value).
fn predict_with(
    data: &std::path::Path,
    checkpoint: &std::path::Path,
    overrides: &[(&str, &str)],
) -> Command {
    first_frame_command("predict", data, checkpoint, overrides)
}

/// `ponnet COMMAND` on the first frame of `data`: its files, intrinsics, ROI, target and
/// camera height as flags, some replaced by `overrides` (flag, value).
fn first_frame_command(
    command: &str,
    data: &std::path::Path,
    checkpoint: &std::path::Path,
    overrides: &[(&str, &str)],
) -> Command {
    let manifest = std::fs::read_to_string(data.join("manifest.jsonl")).unwrap();
    let r: serde_json::Value = serde_json::from_str(manifest.lines().next().unwrap()).unwrap();
    let (k, roi, t) = (&r["intrinsics"], &r["roi"], &r["target"]);
    let flags = [
        (
            "--rgb",
            data.join(r["rgb"].as_str().unwrap()).display().to_string(),
        ),
        (
            "--depth",
            data.join(r["depth"].as_str().unwrap())
                .display()
                .to_string(),
        ),
        (
            "--intrinsics",
            format!("{},{},{},{}", k["fx"], k["fy"], k["cx"], k["cy"]),
        ),
        (
            "--roi",
            format!("{},{},{},{}", roi["x"], roi["y"], roi["w"], roi["h"]),
        ),
        ("--target", format!("{},{},{}", t["w"], t["h"], t["l"])),
        ("--camera-height", r["camera_height"].to_string()),
    ];
    let mut cmd = ponnet();
    cmd.arg(command).arg("--checkpoint").arg(checkpoint);
    for (flag, value) in flags {
        let value = overrides
            .iter()
            .find(|(f, _)| *f == flag)
            .map_or(value, |(_, v)| v.to_string());
        cmd.arg(flag).arg(value);
    }
    cmd
}

#[test]
fn train_evaluate_json_and_predict_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let run = dir.path().join("run");
    simulate_small(&data);
    let text = ok(train_tiny(&data, &run, &[]));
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

    // The same frame's placing areas ranked: its own ROI and a grid, with a heat map.
    let heatmap = dir.path().join("risk.png");
    let json = ok(
        first_frame_command("rank", &data, &run.join("best.safetensors"), &[])
            .args(["--grid", "32", "--json", "--heatmap"])
            .arg(&heatmap)
            .output()
            .unwrap(),
    );
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    let ranked = v["ranked"].as_array().unwrap();
    // 1 given + 5 × 3 grid squares of 32 px every 16 px over 96×72.
    assert_eq!(ranked.len(), 16, "{v}");
    let ps: Vec<f64> = ranked.iter().map(|r| r["p_dc"].as_f64().unwrap()).collect();
    assert!(
        ps.windows(2).all(|w| w[0] <= w[1]),
        "lowest risk first: {ps:?}"
    );
    assert!(ps.iter().all(|p| (0.0..=1.0).contains(p)));
    // The given ROI scores what `predict` gave for it (one batch vs alone).
    let manifest = std::fs::read_to_string(data.join("manifest.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(manifest.lines().next().unwrap()).unwrap();
    let r = &first["roi"];
    let roi = serde_json::json!([r["x"], r["y"], r["w"], r["h"]]);
    let own = ranked.iter().find(|c| c["roi"] == roi).unwrap();
    let own = own["p_dc"].as_f64().unwrap();
    assert!((own - p).abs() < 1e-4, "rank {own} vs predict {p}");
    let png = std::fs::read(&heatmap).unwrap();
    let dims = (
        u32::from_be_bytes(png[16..20].try_into().unwrap()),
        u32::from_be_bytes(png[20..24].try_into().unwrap()),
    );
    assert_eq!(dims, (96, 72), "the heat map covers the frame");
    // No candidates is a clear error.
    let out = ponnet()
        .args(["rank", "--checkpoint"])
        .arg(run.join("best.safetensors"))
        .args("--rgb x.png --depth y.png --intrinsics 1,1,0,0".split(' '))
        .args("--target 0.1,0.1,0.1 --camera-height 1".split(' '))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--roi") && stderr.contains("--grid"),
        "{stderr}"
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
    let out = train_tiny(&data, &run, &["--device", "wgpu"]);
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

/// Runs `ponnet ARGS` and returns (exit code, stderr).
fn fails(args: &[&str]) -> (Option<i32>, String) {
    let out = ponnet().args(args).output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn hostile_flags_are_errors_naming_the_flag_and_the_rule() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    simulate_small(&data);
    let run = dir.path().join("run");
    assert!(ok(train_tiny(&data, &run, &[])).contains("test accuracy"));
    let best = run.join("best.safetensors");
    let d = data.to_str().unwrap();
    // predict: NaN, negative, infinite and fractional values never reach the model; a
    // value that breaks a flag's rule is a usage error (2), a ROI outside the image read
    // from disk a failure (1).
    for (flag, value, rule, code) in [
        ("--camera-height", "NaN", "camera height NaN", 2),
        ("--camera-height", "-1", "camera height -1", 2),
        ("--target", "inf,0.1,0.1", "not a finite number", 2),
        ("--target", "0,0.1,0.1", "target width 0", 2),
        (
            "--intrinsics",
            "-5,500,40,30",
            "focal lengths must be finite and positive",
            2,
        ),
        ("--roi", "1.5,2,10,10", "whole pixel counts", 2),
        ("--roi", "-3,2,10,10", "whole pixel counts", 2),
        ("--roi", "90,60,50,50", "outside the 96x72 frame", 1),
    ] {
        let out = predict_with(&data, &best, &[(flag, value)])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "{flag} {value}: {stderr}");
        assert!(stderr.contains(rule), "{flag} {value}: {stderr}");
    }
    // train: sizes and rates are usage errors (2), overwriting a run a failure (1).
    for (args, code, rule) in [
        (vec!["--batch", "0"], 2, "--batch"),
        (vec!["--size", "0"], 2, "--size"),
        (vec!["--size", "100000"], 2, "--size"),
        (vec!["--lr", "-1"], 2, "--lr"),
        (vec!["--lr", "NaN"], 2, "--lr"),
        (vec!["--epochs", "0"], 2, "--epochs"),
        (vec!["--lr-schedule", "linear"], 2, "constant, cosine"),
        (vec![], 1, "already holds a run"),
    ] {
        let mut all = vec![
            "train",
            "--preset",
            "tiny",
            "--data",
            d,
            "--out",
            run.to_str().unwrap(),
        ];
        all.extend(args.iter());
        let (got, stderr) = fails(&all);
        assert_eq!(got, Some(code), "{args:?}: {stderr}");
        assert!(stderr.contains(rule), "{args:?}: {stderr}");
    }
    // simulate: an existing dataset, absurd counts, overflowing shards, bad sizes.
    for (args, code, rule) in [
        (SMALL_SIM.to_vec(), 1, "already holds a dataset"),
        (
            vec!["--samples", "18446744073709551615", "--shard", "3/4"],
            2,
            "--samples",
        ),
        (vec!["--samples", "0"], 2, "--samples"),
        (vec!["--width", "0"], 2, "--width"),
        (vec!["--height", "100000"], 2, "--height"),
        (vec!["--v-dc", "NaN"], 2, "--v-dc"),
        (vec!["--threads", "0"], 2, "--threads"),
    ] {
        let mut all = vec!["simulate", "--out", d];
        all.extend(args.iter());
        let (got, stderr) = fails(&all);
        assert_eq!(got, Some(code), "{args:?}: {stderr}");
        assert!(stderr.contains(rule), "{args:?}: {stderr}");
    }
    // A checkpoint whose threshold is out of range gives no decision.
    let meta_bad = dir.path().join("bad.safetensors");
    let bytes = std::fs::read(&best).unwrap();
    // The config sits in the header as escaped JSON: `\"threshold\": 0.5`; 0.5 → 2.0.
    let find = |from: usize, needle: &[u8]| {
        from + bytes[from..]
            .windows(needle.len())
            .position(|w| w == needle)
            .expect("in the header")
    };
    let value_at = find(find(0, b"threshold"), b"0.5");
    let mut edited = bytes.clone();
    edited[value_at..value_at + 3].copy_from_slice(b"2.0");
    std::fs::write(&meta_bad, edited).unwrap();
    let out = predict_first_frame(&data, &meta_bad).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("threshold 2 must be within [0, 1]"),
        "{stderr}"
    );
    let (code, stderr) = fails(&[
        "evaluate",
        "--data",
        d,
        "--checkpoint",
        meta_bad.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(1));
    assert!(stderr.contains("threshold"), "{stderr}");
    let (code, _) = fails(&["validate", "--data", d, "--size", "0"]);
    assert_eq!(code, Some(2));
}

/// Starts `ponnet ARGS`, waits until `ready` holds (polling), then kills it with SIGKILL.
/// Returns whether it was still running when killed.
fn kill_when(args: &[std::ffi::OsString], ready: impl Fn() -> bool) -> bool {
    let mut child = ponnet()
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while !ready() && start.elapsed() < std::time::Duration::from_secs(120) {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let running = child.try_wait().unwrap().is_none();
    child.kill().unwrap(); // SIGKILL on Unix: no destructor, no flush
    child.wait().unwrap();
    running
}

#[test]
fn simulate_killed_with_sigkill_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let (reference, killed) = (dir.path().join("reference"), dir.path().join("killed"));
    let args = |out: &std::path::Path| -> Vec<std::ffi::OsString> {
        [
            "simulate",
            "--samples",
            "120",
            "--seed",
            "9",
            "--width",
            "96",
            "--height",
            "72",
            "--threads",
            "1",
            "--out",
        ]
        .iter()
        .map(|s| s.into())
        .chain([out.as_os_str().to_owned()])
        .collect()
    };
    ok(ponnet().args(args(&reference)).output().unwrap());
    let manifest = killed.join("manifest.jsonl");
    let lines =
        || std::fs::read(&manifest).map_or(0, |b| b.iter().filter(|c| **c == b'\n').count());
    assert!(
        kill_when(&args(&killed), || lines() >= 10),
        "simulate ended before the kill"
    );
    let left = lines();
    assert!((10..120).contains(&left), "{left} lines after the kill");
    // A rerun refuses; --resume completes it, byte for byte the uninterrupted dataset.
    let out = ponnet().args(args(&killed)).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let mut resume = args(&killed);
    resume.push("--resume".into());
    ok(ponnet().args(resume).output().unwrap());
    assert_eq!(lines(), 120);
    let files = |root: &std::path::Path| ponnet_data::dataset_files(root).unwrap();
    assert!(
        files(&killed) == files(&reference),
        "resumed dataset differs"
    );
    ponnet_device::testing::notice(&format!(
        "simulate: killed at {left}/120 manifest lines, resumed to identical bytes"
    ));
}

#[test]
fn train_killed_with_sigkill_resumes_to_the_same_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    simulate_small(&data);
    let args = |out: &std::path::Path| -> Vec<std::ffi::OsString> {
        [
            "train", "--preset", "tiny", "--epochs", "4", "--batch", "8", "--seed", "2", "--data",
        ]
        .iter()
        .map(|s| s.into())
        .chain([
            data.as_os_str().to_owned(),
            "--out".into(),
            out.as_os_str().to_owned(),
        ])
        .collect()
    };
    let (reference, killed) = (dir.path().join("reference"), dir.path().join("killed"));
    ok(ponnet().args(args(&reference)).output().unwrap());
    let metrics = killed.join("metrics.jsonl");
    let epochs = || std::fs::read_to_string(&metrics).map_or(0, |t| t.lines().count());
    assert!(
        kill_when(&args(&killed), || epochs() >= 1),
        "train ended before the kill"
    );
    let done = epochs();
    assert!((1..4).contains(&done), "{done} epochs before the kill");
    let mut resume = args(&killed);
    resume.push("--resume".into());
    ok(ponnet().args(resume).output().unwrap());
    // Same epochs, same numbers (the wall-clock seconds aside), nothing left behind.
    let strip = |p: &std::path::Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(p.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("seconds");
                v
            })
            .collect()
    };
    assert_eq!(strip(&killed), strip(&reference));
    let temps: Vec<_> = std::fs::read_dir(&killed)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(temps.is_empty(), "temporary files left: {temps:?}");
    ponnet_device::testing::notice(&format!(
        "train: killed after {done}/4 epochs, resumed to identical metrics"
    ));
}

#[test]
fn calibrate_fits_on_valid_and_predict_uses_the_stored_temperature_and_threshold() {
    let dir = tempfile::tempdir().unwrap();
    let (data, run) = (dir.path().join("data"), dir.path().join("run"));
    ok(ponnet()
        .args([
            "simulate",
            "--samples",
            "120",
            "--seed",
            "5",
            "--width",
            "96",
            "--height",
            "72",
            "--out",
        ])
        .arg(&data)
        .output()
        .unwrap());
    ok(train_tiny(&data, &run, &[]));
    let (best, calibrated) = (
        run.join("best.safetensors"),
        dir.path().join("calibrated.safetensors"),
    );
    let calibrate = || {
        let mut cmd = ponnet();
        cmd.args(["calibrate", "--max-fnr", "0.1", "--data"])
            .arg(&data)
            .arg("--checkpoint")
            .arg(&best)
            .arg("--out")
            .arg(&calibrated);
        cmd
    };
    let report: serde_json::Value =
        serde_json::from_str(ok(calibrate().output().unwrap()).trim()).unwrap();
    let (before, after) = (&report["valid"]["before"], &report["valid"]["after"]);
    // The fit minimises the validation NLL: never above the uncalibrated one.
    assert!(
        number(after, "nll") <= number(before, "nll") + 1e-12,
        "{report}"
    );
    assert!(number(after, "fnr") <= 0.1, "{report}");
    let t = number(after, "temperature");
    let threshold = number(after, "threshold");
    assert!(t > 0.0 && (0.0..=1.0).contains(&threshold));
    for side in ["before", "after"] {
        for key in ["fnr", "fpr", "ece", "roc_auc", "pr_auc"] {
            assert!(
                (0.0..=1.0).contains(&number(&report["test"][side], key)),
                "{report}"
            );
        }
    }
    for png in ["reliability.png", "roc.png", "pr.png"] {
        assert!(
            dir.path()
                .join("calibrated.calibration")
                .join(png)
                .is_file(),
            "{png}"
        );
    }
    // Never overwritten by accident.
    let out = calibrate().output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--force"));

    // evaluate and predict read the stored temperature and threshold.
    let json = ok(ponnet()
        .args(["evaluate", "--json", "--split", "valid", "--data"])
        .arg(&data)
        .arg("--checkpoint")
        .arg(&calibrated)
        .output()
        .unwrap());
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    assert!((number(&v["calibration"], "temperature") - t).abs() < 1e-9);
    assert!((number(&v["calibration"], "nll") - number(after, "nll")).abs() < 1e-6);
    let p = |checkpoint: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(ok(predict_first_frame(&data, checkpoint).output().unwrap()).trim())
            .unwrap()
    };
    let (raw, cal) = (p(&best), p(&calibrated));
    let p_raw = number(&raw, "p_dc");
    let logit = (p_raw / (1.0 - p_raw)).ln();
    let expected = 1.0 / (1.0 + (-logit / t).exp());
    assert!(
        (number(&cal, "p_dc") - expected).abs() < 1e-4,
        "{cal} vs σ(logit / {t}) = {expected}"
    );
    assert_eq!(
        cal["decision"],
        if number(&cal, "p_dc") >= threshold {
            "DC"
        } else {
            "NDC"
        }
    );
    assert!((number(&cal, "threshold") - threshold).abs() < 1e-9);
}

/// A results line of `row` trial `trial` at input `size` on dataset `dataset`.
fn result_line(dataset: &str, size: usize, row: &str, trial: usize, correct: &str) -> String {
    let right = correct.bytes().filter(|&c| c == b'1').count();
    serde_json::json!({
        "plan": {"dataset": dataset, "scale": "small", "input_size": size, "epochs": 3},
        "row": row, "trial": trial, "best_epoch": 1,
        "accuracy": right as f64 / correct.len() as f64,
        "perception": {"m": [[0, 0], [0, 0]]}, "rgb": null, "depth": null, "types": {},
        "correct": correct, "seconds": 1.0,
    })
    .to_string()
}

#[test]
fn compare_pairs_rows_of_two_logs_and_names_bad_selections() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("s96"), dir.path().join("s64.jsonl"));
    std::fs::create_dir_all(&a).unwrap();
    let lines = |lines: [String; 2]| lines.join("\n") + "\n";
    std::fs::write(
        a.join("results.jsonl"),
        lines([
            result_line("d", 96, "ponnet", 0, "1111100000"),
            result_line("d", 96, "ponnet", 1, "1111110000"),
        ]),
    )
    .unwrap();
    std::fs::write(
        &b,
        lines([
            result_line("d", 64, "ponnet", 0, "1111111100"),
            result_line("d", 64, "plane", 0, "1111111000"),
        ]),
    )
    .unwrap();
    let sel = |p: &std::path::Path, rest: &str| format!("{}:{rest}", p.display());
    let out = ponnet()
        .args([
            "compare",
            &sel(&a, "ponnet:0"),
            &sel(&b, "ponnet"),
            "--json",
        ])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_str(&ok(out)).unwrap();
    assert!(
        (number(&v["test"], "difference") + 0.3).abs() < 1e-12,
        "{v}"
    );
    assert_eq!(v["test_samples"], 10);
    assert_eq!(v["a"]["plan"]["input_size"], 96);
    let text = ok(ponnet()
        .args(["compare", &sel(&a, "ponnet"), &sel(&b, "plane")])
        .output()
        .unwrap());
    assert!(text.contains("a − b: -15.00"), "{text}");
    // A spelling that is no selection is a usage error; a row the log lacks names the file.
    let (code, err) = fails(&["compare", "ponnet", &sel(&b, "plane")]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("LOG:ROW"), "{err}");
    let (code, err) = fails(&["compare", &sel(&a, "type2-depth"), &sel(&b, "plane")]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("results.jsonl") && err.contains("no trial of row 'type2-depth'"),
        "{err}"
    );
}

#[test]
fn curve_draws_a_line_per_recipe_and_names_a_folder_without_a_cut() {
    let dir = tempfile::tempdir().unwrap();
    let point = |name: &str, schedule: Option<&str>, correct: [&str; 2]| {
        let folder = dir.path().join(name);
        std::fs::create_dir_all(&folder).unwrap();
        let line = |row: &str, correct: &str| {
            let mut v: serde_json::Value =
                serde_json::from_str(&result_line("d", 64, row, 0, correct)).unwrap();
            v["plan"]["train_samples"] = 1000.into();
            if let Some(s) = schedule {
                v["plan"]["lr_schedule"] = s.into();
            }
            v.to_string()
        };
        let text = line("plane", correct[0]) + "\n" + &line("ponnet", correct[1]) + "\n";
        std::fs::write(folder.join("results.jsonl"), text).unwrap();
        folder
    };
    let held = point("n1000", None, ["1111100000", "1111110000"]);
    let cosine = point("n1000-cosine", Some("cosine"), ["1111100000", "1111111100"]);
    let out = dir.path().join("summary");
    let list = format!("{},{}", held.display(), cosine.display());
    let text = ok(ponnet()
        .args(["curve", "--ablations", &list, "--out"])
        .arg(&out)
        .output()
        .unwrap());
    assert!(
        text.contains("| ponnet (small, 64², 3 epochs) | 1000 | 1 | 60.00")
            && text.contains(
                "| ponnet (small, 64², 3 epochs, cosine learning rate) | 1000 | 1 | 80.00"
            ),
        "{text}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("curve.json")).unwrap()).unwrap();
    assert_eq!(
        json["points"][1]["recipe"]["lr_schedule"], "cosine",
        "{json}"
    );
    assert!(out.join("curve.png").is_file() && out.join("curve.md").is_file());
    let only = ok(ponnet()
        .args([
            "curve",
            "--ablations",
            &list,
            "--rows",
            "ponnet,type4",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap());
    assert!(
        only.contains("| ponnet (") && !only.contains("type4"),
        "{only}"
    );
    let out_s = out.display().to_string();
    let (code, err) = fails(&[
        "curve",
        "--ablations",
        &list,
        "--rows",
        "type4",
        "--out",
        &out_s,
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("none of the rows type4"), "{err}");

    let uncut = dir.path().join("whole");
    std::fs::create_dir_all(&uncut).unwrap();
    std::fs::write(
        uncut.join("results.jsonl"),
        result_line("d", 64, "ponnet", 0, "1111100000") + "\n",
    )
    .unwrap();
    let list = format!("{},{}", held.display(), uncut.display());
    let unused = dir.path().join("unused").display().to_string();
    let (code, err) = fails(&["curve", "--ablations", &list, "--out", &unused]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("whole") && err.contains("without --train-samples"),
        "{err}"
    );
    assert!(
        !dir.path().join("unused").exists(),
        "nothing written on an error"
    );
}

#[test]
fn ceiling_places_samples_again_resumes_and_scores_a_row_against_it() {
    let dir = tempfile::tempdir().unwrap();
    let (data, out) = (dir.path().join("data"), dir.path().join("ceiling"));
    simulate_small(&data);
    let run = |extra: &[&str]| {
        let mut c = ponnet();
        c.args(["ceiling", "--seed", "4", "--width", "96", "--height", "72"])
            .args(["--speeds", "2", "--data"])
            .arg(&data)
            .arg("--out")
            .arg(&out)
            .args(extra);
        c.output().unwrap()
    };
    let md = ok(run(&["--samples", "2"]));
    assert!(
        md.contains("2 samples, each placed again at 2 hand speeds"),
        "{md}"
    );
    let log = || std::fs::read_to_string(out.join("relabel.jsonl")).unwrap();
    let first = log();
    assert_eq!(first.lines().count(), 2);
    // A longer run keeps the lines it finds and adds the rest of the test split.
    let splits = ponnet_data::Splits::open(&data, ponnet_train::SPLIT_SEED).unwrap();
    let test = splits.records(ponnet_data::Split::Test);
    let key = ponnet_data::dataset_content_fingerprint(&splits).unwrap();
    let rows = dir.path().join("rows.jsonl");
    let correct: String = (0..test.len())
        .map(|i| if i == 0 { '0' } else { '1' })
        .collect();
    let line = result_line(&format!("{key:016x}"), 64, "ponnet", 0, &correct);
    std::fs::write(&rows, line + "\n").unwrap();
    let against = format!("{}:ponnet", rows.display());
    let md = ok(run(&["--against", &against]));
    assert!(log().starts_with(&first), "{}", log());
    assert_eq!(log().lines().count(), test.len());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("ceiling.json")).unwrap()).unwrap();
    assert_eq!(report["ceiling"]["samples"], test.len());
    let all = number(&report["against"][0]["all"], "mean");
    assert!(
        (all - (test.len() - 1) as f64 / test.len() as f64).abs() < 1e-12,
        "{report}"
    );
    assert!(md.contains(&format!("| {against} |")), "{md}");
    // Another seed is named a mismatch; a bad grid and a row on part of the split are usage errors.
    let other = dir.path().join("other");
    let (code, err) = fails(&[
        "ceiling",
        "--seed",
        "5",
        "--width",
        "96",
        "--height",
        "72",
        "--samples",
        "1",
        "--data",
        data.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("seed 5") && err.contains("pass the dataset's own"),
        "{err}"
    );
    let (code, err) = fails(&[
        "ceiling",
        "--seed",
        "4",
        "--speeds",
        "1",
        "--data",
        data.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--speeds 1"), "{err}");
    let (code, err) = fails(&[
        "ceiling",
        "--seed",
        "4",
        "--samples",
        "0",
        "--data",
        data.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--samples 0: must be at least 1"), "{err}");
    let (code, err) = fails(&[
        "ceiling",
        "--seed",
        "4",
        "--samples",
        "1",
        "--against",
        &against,
        "--data",
        data.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("--against") && err.contains("whole test split"),
        "{err}"
    );
}
