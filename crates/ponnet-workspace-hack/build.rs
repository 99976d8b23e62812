//! Empty: Cargo resolves a crate's `[build-dependencies]` only when it has a build script,
//! and this crate's pin the host-side features (see `Cargo.toml`).
fn main() {}
