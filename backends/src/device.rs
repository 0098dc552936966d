//! The device catalogue: every Burn device qcreep can be built with, by name, and a probe that
//! says whether it is present on this machine; the working precision ([`Precision`]); and the
//! one copy of a tensor's values to the host ([`host`]).
use crate::BackendError;
pub use qcreep_params::Precision;
use burn::tensor::{DType, Device, Tensor};

/// A named device kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DeviceName {
    /// Burn's pure-Rust CPU backend.
    Flex,
    /// Burn's ndarray CPU backend.
    NdArray,
    /// wgpu (Vulkan, Metal, …; on a machine without a GPU, Mesa's llvmpipe/lavapipe).
    Wgpu,
    /// CubeCL's CPU runtime (feature `cpu`, off by default: its build downloads LLVM).
    Cpu,
    /// CUDA (feature `cuda`, off by default).
    Cuda,
}

impl DeviceName {
    /// Every kind, in catalogue order.
    pub const ALL: [DeviceName; 5] = [DeviceName::Flex, DeviceName::NdArray, DeviceName::Wgpu, DeviceName::Cpu, DeviceName::Cuda];

    /// The CLI name.
    pub fn as_str(self) -> &'static str {
        match self {
            DeviceName::Flex => "flex",
            DeviceName::NdArray => "ndarray",
            DeviceName::Wgpu => "wgpu",
            DeviceName::Cpu => "cpu",
            DeviceName::Cuda => "cuda",
        }
    }

    /// Parse a CLI name.
    pub fn parse(s: &str) -> Result<Self, BackendError> {
        Self::ALL.into_iter().find(|d| d.as_str() == s).ok_or_else(|| BackendError::UnknownDevice { name: s.to_string() })
    }

    /// Whether this build includes the device.
    pub fn compiled(self) -> bool {
        match self {
            DeviceName::Flex | DeviceName::NdArray | DeviceName::Wgpu => true,
            DeviceName::Cpu => cfg!(feature = "cpu"),
            DeviceName::Cuda => cfg!(feature = "cuda"),
        }
    }

    /// The Burn device (not yet probed).
    pub fn device(self) -> Result<Device, BackendError> {
        #[allow(deprecated)] // burn-ndarray is deprecated upstream; qcreep still gates on it.
        match self {
            DeviceName::Flex => Ok(Device::flex()),
            DeviceName::NdArray => Ok(Device::ndarray()),
            DeviceName::Wgpu => Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
            #[cfg(feature = "cpu")]
            DeviceName::Cpu => Ok(Device::cpu()),
            #[cfg(feature = "cuda")]
            DeviceName::Cuda => Ok(Device::cuda(0)),
            #[allow(unreachable_patterns)]
            other => Err(BackendError::NotCompiled { name: other.as_str() }),
        }
    }

    /// Open the device and run one tiny computation on it; an error says why it is not usable.
    pub fn probe(self) -> Result<Device, BackendError> {
        let device = self.device()?;
        let dev = device.clone();
        let prev = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let r = std::panic::catch_unwind(move || {
            let t = Tensor::<1>::from_floats([1.0, 2.0], &dev);
            t.sum().into_data().iter::<f64>().next()
        });
        std::panic::set_hook(prev);
        match r {
            Ok(Some(v)) if (v - 3.0).abs() < 1e-6 => Ok(device),
            Ok(v) => Err(BackendError::DeviceUnavailable { name: self.as_str(), why: format!("1 + 2 gave {v:?}") }),
            Err(e) => {
                let why = e
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "panicked while opening".into());
                Err(BackendError::DeviceUnavailable { name: self.as_str(), why: why.lines().next().unwrap_or("").to_string() })
            }
        }
    }

    /// Every compiled kind.
    pub fn compiled_all() -> Vec<DeviceName> {
        Self::ALL.into_iter().filter(|d| d.compiled()).collect()
    }
}

/// The Burn dtype of a [`Precision`] (the precision itself is host-side, `qcreep-params`).
pub trait PrecisionExt {
    /// The Burn dtype.
    fn dtype(self) -> DType;
}

impl PrecisionExt for Precision {
    fn dtype(self) -> DType {
        match self {
            Precision::F32 => DType::F32,
            Precision::F64 => DType::F64,
        }
    }
}

/// The values of a tensor on the host, as f64, C order.
pub fn host<const D: usize>(t: &Tensor<D>) -> Vec<f64> {
    t.to_data().iter::<f64>().collect()
}
