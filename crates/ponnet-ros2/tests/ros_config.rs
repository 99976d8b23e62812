//! The node configured the ROS 2 way: the shipped parameters file and `-p` reach the
//! binary's flags (a wrong name is refused with the node's parameter list), the launch
//! file is valid Python that passes a parameters file, and `ponnet_msgs` is a ROS 2
//! interface package whose build lists every message and depends on what they use.

use std::path::Path;
use std::process::Command;

const DIR: &str = env!("CARGO_MANIFEST_DIR");

/// The binary's exit status and stderr for `args` (it stops at the first error).
fn node(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ponnet-ros2"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_parameters_file_and_p_reach_the_flags() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.safetensors");
    let file = format!("{DIR}/config/ponnet.yaml");
    let checkpoint = format!("checkpoint:={}", missing.display());
    // Every parameter of the file is a flag the node accepts: it gets as far as the
    // checkpoint, which -p replaced.
    let (ok, stderr) = node(&["--ros-args", "--params-file", &file, "-p", &checkpoint]);
    assert!(!ok && stderr.contains("missing.safetensors"), "{stderr}");
    assert!(!stderr.contains("parameter"), "{stderr}");
    // A name the node does not have: refused with the names it has.
    let (ok, stderr) = node(&[
        "--ros-args",
        "--params-file",
        &file,
        "-p",
        "camera_hieght:=1",
    ]);
    assert!(!ok, "{stderr}");
    assert!(
        stderr.contains("-p: parameter \"camera_hieght\" is not one of this node's")
            && stderr.contains("camera_height")
            && stderr.contains("sync_tolerance_ms"),
        "{stderr}"
    );
    // A value the flag refuses names the flag and the rule.
    let (ok, stderr) = node(&[
        "--ros-args",
        "--params-file",
        &file,
        "-p",
        "camera_height:=-1",
    ]);
    assert!(!ok && stderr.contains("--camera-height"), "{stderr}");
}

#[test]
fn the_launch_file_passes_a_parameters_file() {
    let launch = format!("{DIR}/launch/ponnet.launch.py");
    let status = Command::new("python3")
        // Parsed, not compiled: nothing is written beside the source.
        .args([
            "-c",
            "import ast, sys; ast.parse(open(sys.argv[1]).read())",
            &launch,
        ])
        .status()
        .expect("python3");
    assert!(status.success(), "{launch} is not valid Python");
    let text = std::fs::read_to_string(&launch).unwrap();
    assert!(text.contains("\"--params-file\"") && text.contains("\"__node:=\""));
    assert!(
        text.contains("\"config\", \"ponnet.yaml\"")
            && Path::new(DIR).join("config/ponnet.yaml").is_file()
    );
}

#[test]
fn ponnet_msgs_is_an_interface_package() {
    let package = Path::new(DIR).join("ponnet_msgs");
    let cmake = std::fs::read_to_string(package.join("CMakeLists.txt")).unwrap();
    let xml = std::fs::read_to_string(package.join("package.xml")).unwrap();
    assert!(cmake.contains("project(ponnet_msgs)") && xml.contains("<name>ponnet_msgs</name>"));
    assert!(xml.contains("<member_of_group>rosidl_interface_packages</member_of_group>"));
    let mut messages: Vec<String> = std::fs::read_dir(package.join("msg"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    messages.sort();
    assert_eq!(messages, ["CollisionRisk.msg", "PlacingRequest.msg"]);
    for message in &messages {
        assert!(
            cmake.contains(&format!("\"msg/{message}\"")),
            "CMakeLists.txt lacks {message}"
        );
        let text = std::fs::read_to_string(package.join("msg").join(message)).unwrap();
        // Each package a field's type comes from is a dependency of the build and package.
        for line in text.lines().map(|l| l.split('#').next().unwrap().trim()) {
            let Some((pkg, _)) = line
                .split_whitespace()
                .next()
                .and_then(|t| t.split_once('/'))
            else {
                continue;
            };
            assert!(
                xml.contains(&format!("<depend>{pkg}</depend>")),
                "package.xml: {pkg} ({message})"
            );
            assert!(
                cmake.contains(&format!("find_package({pkg} REQUIRED)")),
                "CMakeLists.txt: {pkg}"
            );
            assert!(cmake.contains("DEPENDENCIES") && cmake.contains(pkg));
        }
    }
}
