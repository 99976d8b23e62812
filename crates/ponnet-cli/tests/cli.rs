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
