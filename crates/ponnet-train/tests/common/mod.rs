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

/// Held by each test of a binary that trains: training seeds the backend's random number
/// generator, which is one per process, so two trainings at once would interleave their
/// draws and the determinism checks would compare different initialisations.
#[allow(dead_code)] // binaries with a single training test do not need it
pub fn one_training_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}
