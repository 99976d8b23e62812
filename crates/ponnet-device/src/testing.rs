//! For test suites: the wgpu device when the machine has an adapter, and a line in the
//! test output either way — never a silent pass.

use std::io::Write;

use crate::{DeviceChoice, OpenDevice, WgpuSelector, open};

/// Set to `1` to make a missing wgpu adapter fail the tests instead of skipping them (CI
/// sets it: its machine has Mesa's OpenGL).
pub const REQUIRE_WGPU: &str = "PONNET_REQUIRE_WGPU";

/// Burn's default wgpu device for the test `test`, or `None` (with a `SKIPPED` line on
/// stderr) when there is no adapter. The line bypasses the test harness's capture, so it
/// shows in `cargo test` output.
///
/// # Panics
/// When no adapter opens and [`REQUIRE_WGPU`] is set: a required check must not vanish.
pub fn wgpu_or_skip(test: &str) -> Option<OpenDevice> {
    match open(&DeviceChoice::Wgpu(WgpuSelector::Auto)) {
        Ok(device) => {
            notice(&format!("{test}: running on {}", device.describe()));
            Some(device)
        }
        Err(e) if required() => panic!("{test}: {REQUIRE_WGPU} is set, but {e}"),
        Err(e) => {
            notice(&format!("{test}: SKIPPED, no wgpu device: {e}"));
            None
        }
    }
}

fn required() -> bool {
    std::env::var(REQUIRE_WGPU).is_ok_and(|v| !v.is_empty() && v != "0")
}

/// Writes straight to stderr: libtest captures `eprintln!`, not the stream itself.
pub fn notice(line: &str) {
    let _ = writeln!(std::io::stderr().lock(), "[test] {line}");
}
