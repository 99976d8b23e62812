//! The `--device` value: which Burn backend, and for wgpu which adapter.

use std::fmt;
use std::str::FromStr;

use crate::DeviceError;

/// The device a command runs on, as typed on the command line.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub enum DeviceChoice {
    /// Burn's pure-Rust CPU backend (`flex`, also `cpu`): the default.
    #[default]
    Flex,
    /// Burn's NdArray CPU backend (`ndarray`), kept as a second CPU reference.
    NdArray,
    /// A wgpu adapter (`wgpu`, `wgpu:N`, `wgpu:<api>`).
    Wgpu(WgpuSelector),
}

/// Which wgpu adapter a [`DeviceChoice::Wgpu`] means.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub enum WgpuSelector {
    /// `wgpu`: Burn's own pick — the first graphics API of Vulkan, DX12, OpenGL (Metal on
    /// macOS) with a hardware adapter, else one with a software one; on it the high-power
    /// adapter; `CUBECL_WGPU_DEFAULT_DEVICE` (e.g. `DiscreteGpu(1)`, `Cpu`) overrides it.
    #[default]
    Auto,
    /// `wgpu:vulkan`, `wgpu:gl` …: Burn's pick on one graphics API, never another.
    Api(GraphicsApi),
    /// `wgpu:N`: adapter `N` of [`list_adapters`](crate::list_adapters) (`ponnet devices`).
    Index(usize),
}

/// A graphics API wgpu can run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GraphicsApi {
    /// Vulkan (Linux, Windows, Android).
    Vulkan,
    /// Metal (macOS, iOS).
    Metal,
    /// DirectX 12 (Windows).
    Dx12,
    /// OpenGL / OpenGL ES through EGL (Linux, also Mesa's llvmpipe without a GPU).
    Gl,
}

impl GraphicsApi {
    /// Every API, in the order Burn's automatic choice tries them on Linux and Windows.
    pub const ALL: [GraphicsApi; 4] = [Self::Vulkan, Self::Metal, Self::Dx12, Self::Gl];

    /// The name used in `--device wgpu:<api>`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Vulkan => "vulkan",
            Self::Metal => "metal",
            Self::Dx12 => "dx12",
            Self::Gl => "gl",
        }
    }
}

impl fmt::Display for GraphicsApi {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Vulkan => "Vulkan",
            Self::Metal => "Metal",
            Self::Dx12 => "DX12",
            Self::Gl => "OpenGL",
        })
    }
}

impl FromStr for DeviceChoice {
    type Err = DeviceError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let lower = s.trim().to_ascii_lowercase();
        let parse_error = || DeviceError::Parse {
            input: s.to_string(),
        };
        Ok(match lower.as_str() {
            "flex" | "cpu" => Self::Flex,
            "ndarray" => Self::NdArray,
            "wgpu" | "gpu" => Self::Wgpu(WgpuSelector::Auto),
            other => {
                let rest = other.strip_prefix("wgpu:").ok_or_else(parse_error)?;
                if let Some(api) = GraphicsApi::ALL.into_iter().find(|a| a.name() == rest) {
                    Self::Wgpu(WgpuSelector::Api(api))
                } else if rest == "opengl" {
                    Self::Wgpu(WgpuSelector::Api(GraphicsApi::Gl))
                } else if !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit()) {
                    Self::Wgpu(WgpuSelector::Index(
                        rest.parse().map_err(|_| parse_error())?,
                    ))
                } else {
                    return Err(parse_error());
                }
            }
        })
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Flex => f.write_str("flex"),
            Self::NdArray => f.write_str("ndarray"),
            Self::Wgpu(WgpuSelector::Auto) => f.write_str("wgpu"),
            Self::Wgpu(WgpuSelector::Api(api)) => write!(f, "wgpu:{}", api.name()),
            Self::Wgpu(WgpuSelector::Index(i)) => write!(f, "wgpu:{i}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_spelling_round_trips_and_bad_ones_are_errors() {
        for (text, want) in [
            ("flex", DeviceChoice::Flex),
            ("CPU", DeviceChoice::Flex),
            ("ndarray", DeviceChoice::NdArray),
            ("wgpu", DeviceChoice::Wgpu(WgpuSelector::Auto)),
            ("gpu", DeviceChoice::Wgpu(WgpuSelector::Auto)),
            ("wgpu:0", DeviceChoice::Wgpu(WgpuSelector::Index(0))),
            ("wgpu:12", DeviceChoice::Wgpu(WgpuSelector::Index(12))),
            (
                "wgpu:gl",
                DeviceChoice::Wgpu(WgpuSelector::Api(GraphicsApi::Gl)),
            ),
            (
                "wgpu:OpenGL",
                DeviceChoice::Wgpu(WgpuSelector::Api(GraphicsApi::Gl)),
            ),
            (
                "wgpu:vulkan",
                DeviceChoice::Wgpu(WgpuSelector::Api(GraphicsApi::Vulkan)),
            ),
        ] {
            let got: DeviceChoice = text.parse().unwrap();
            assert_eq!(got, want, "{text}");
            assert_eq!(got.to_string().parse::<DeviceChoice>().unwrap(), want);
        }
        for bad in [
            "",
            "cuda",
            "wgpu:",
            "wgpu:-1",
            "wgpu:1.5",
            "wgpu:99999999999999999999999",
            "wgpu:x",
        ] {
            let err = bad.parse::<DeviceChoice>().unwrap_err().to_string();
            assert!(
                err.contains(&format!("'{bad}'")) && err.contains("wgpu:N"),
                "{err}"
            );
        }
    }
}
