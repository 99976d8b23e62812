//! Helpers shared by the training tests (each test binary uses some of them).

use std::path::Path;

/// `samples` simulated samples at 96×72 from `seed` (the seeded 10:1:1 split).
pub fn simulated_dataset(dir: &Path, samples: u64, seed: u64) {
    let cfg = ponnet_sim::SimConfig {
        width: 96,
        height: 72,
        ..Default::default()
    };
    ponnet_sim::generate(
        dir,
        samples,
        seed,
        (0, 1),
        &cfg,
        ponnet_sim::WriteMode::New,
        |_| {},
    )
    .unwrap();
}

/// 48 simulated samples at 96×72 (40 train, 4 valid, 4 test).
#[allow(dead_code)]
pub fn tiny_dataset(dir: &Path) {
    simulated_dataset(dir, 48, 21);
}
