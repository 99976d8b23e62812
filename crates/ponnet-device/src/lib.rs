//! The device a PonNet command, test or robot runs on.
//!
//! [`DeviceChoice`] is the typed `--device` value (`flex`, `ndarray`, `wgpu`, `wgpu:N`,
//! `wgpu:gl` …); [`open`] turns it into a Burn [`Device`](burn::tensor::Device) and, for wgpu,
//! names the adapter it landed on ([`AdapterInfo`]), so a software rasterizer never slows a
//! run down without a word. [`list_adapters`] is what `ponnet devices` prints and what
//! `wgpu:N` indexes.

#![warn(missing_docs)]

mod adapter;
mod choice;
mod error;
mod open;
pub mod testing;

pub use adapter::{AdapterInfo, AdapterKind, list_adapters};
pub use choice::{DeviceChoice, GraphicsApi, WgpuSelector};
pub use error::DeviceError;
pub use open::{OpenDevice, open};
