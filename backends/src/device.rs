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
    /// wgpu (Vulkan, Metal, …; on a machine without a GPU, Mesa's llvmpipe/lavapipe), without
    /// Burn's kernel fusion and autotune: the build's default.
    Wgpu,
    /// wgpu as Burn's defaults build it: `burn-fusion` over the cubecl backend, with autotune
    /// (feature `wgpu-fusion`). Burn 0.22 has one cubecl backend per build (`burn_cubecl::Cube`
    /// is `Fusion<CubeBackend>` under its `fusion` feature), so this device replaces [`Wgpu`]
    /// in the build that has it: the two are gated by two builds, never one process.
    ///
    /// [`Wgpu`]: DeviceName::Wgpu
    WgpuFusion,
    /// CubeCL's CPU runtime (feature `cpu`, off by default: its build downloads LLVM).
    Cpu,
    /// CUDA (feature `cuda`, off by default).
    Cuda,
}

impl DeviceName {
    /// Every kind, in catalogue order.
    pub const ALL: [DeviceName; 6] = [DeviceName::Flex, DeviceName::NdArray, DeviceName::Wgpu, DeviceName::WgpuFusion, DeviceName::Cpu, DeviceName::Cuda];

    /// The CLI name.
    pub fn as_str(self) -> &'static str {
        match self {
            DeviceName::Flex => "flex",
            DeviceName::NdArray => "ndarray",
            DeviceName::Wgpu => "wgpu",
            DeviceName::WgpuFusion => "wgpu-fusion",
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
        self.not_compiled_why().is_none()
    }

    /// Why this build does not include the device (how to get a build that does); `None` when
    /// it does.
    pub fn not_compiled_why(self) -> Option<&'static str> {
        match self {
            DeviceName::Flex | DeviceName::NdArray => None,
            DeviceName::Wgpu if cfg!(feature = "wgpu-fusion") => Some(
                "this build has the cargo feature `wgpu-fusion`, which turns Burn's one cubecl backend into the fused one (wgpu-fusion); plain wgpu is the build without it",
            ),
            DeviceName::Wgpu => None,
            DeviceName::WgpuFusion if cfg!(feature = "wgpu-fusion") => None,
            DeviceName::WgpuFusion => Some("enable the cargo feature `wgpu-fusion` (Burn's fusion and autotune; that build has no plain wgpu)"),
            DeviceName::Cpu if cfg!(feature = "cpu") => None,
            DeviceName::Cpu => Some("enable the cargo feature `cpu` (its build downloads LLVM)"),
            DeviceName::Cuda if cfg!(feature = "cuda") => None,
            DeviceName::Cuda => Some("enable the cargo feature `cuda`"),
        }
    }

    /// The Burn device (not yet probed).
    pub fn device(self) -> Result<Device, BackendError> {
        if let Some(why) = self.not_compiled_why() {
            return Err(BackendError::NotCompiled { name: self.as_str(), why });
        }
        #[allow(deprecated)] // burn-ndarray is deprecated upstream; qcreep still gates on it.
        match self {
            DeviceName::Flex => Ok(Device::flex()),
            DeviceName::NdArray => Ok(Device::ndarray()),
            // The same constructor in both builds: with `wgpu-fusion`, Burn's dispatch device
            // wraps the cubecl backend in `burn_fusion::Fusion`.
            DeviceName::Wgpu | DeviceName::WgpuFusion => Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
            #[cfg(feature = "cpu")]
            DeviceName::Cpu => Ok(Device::cpu()),
            #[cfg(feature = "cuda")]
            DeviceName::Cuda => Ok(Device::cuda(0)),
            #[allow(unreachable_patterns)]
            other => Err(BackendError::NotCompiled { name: other.as_str(), why: "not compiled" }),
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
