//! No code: this crate exists for its `Cargo.toml`, which asks each dependency shared by the
//! workspace's commands for the union of the features its members use, so the quickstart's
//! build, the test build and the command line's build resolve one feature set and share one
//! compiled Burn stack (see that manifest's comment and `.ci/same-features`).
