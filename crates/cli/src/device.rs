//! `--device`: which compiled-in burn backend runs the tensors.

use burn::tensor::Device;
use clap::ValueEnum;

/// A burn CPU backend.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum DeviceKind {
    /// burn's pure-Rust `flex` backend (default, fastest here).
    #[default]
    Flex,
    /// The deprecated `ndarray` backend (needs the `ndarray` cargo feature).
    Ndarray,
}

impl DeviceKind {
    /// The device; `autodiff` wraps it for training and editing.
    pub fn device(self, autodiff: bool) -> anyhow::Result<Device> {
        let d = match self {
            DeviceKind::Flex => Device::flex(),
            DeviceKind::Ndarray => ndarray()?,
        };
        Ok(if autodiff { d.autodiff() } else { d })
    }
}

#[cfg(feature = "ndarray")]
#[allow(deprecated)] // burn-ndarray is deprecated in 0.22; kept for comparison
fn ndarray() -> anyhow::Result<Device> {
    Ok(Device::ndarray())
}

#[cfg(not(feature = "ndarray"))]
fn ndarray() -> anyhow::Result<Device> {
    anyhow::bail!("--device ndarray: this idrag was built without the `ndarray` cargo feature")
}
