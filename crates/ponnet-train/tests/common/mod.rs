//! Helpers shared by the training tests.

use std::path::Path;

/// 48 simulated samples at 96×72 (40 train, 4 valid, 4 test).
pub fn tiny_dataset(dir: &Path) {
    let cfg = ponnet_sim::SimConfig {
        width: 96,
        height: 72,
        ..Default::default()
    };
    ponnet_sim::generate(
        dir,
        48,
        21,
        (0, 1),
        &cfg,
        ponnet_sim::WriteMode::New,
        |_| {},
    )
    .unwrap();
}
