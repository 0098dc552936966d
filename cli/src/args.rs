//! Arguments shared by several subcommands (`eval`, `diff`, `train`, `bench step`): the level-2
//! convention and the choice of quantum primitives.
use clap::ValueEnum;
use qcreep_backends::layers::{ConvPath, Convention, Embedding, Expm};

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum ConventionArg {
    Code,
    Paper,
}

impl From<ConventionArg> for Convention {
    fn from(c: ConventionArg) -> Self {
        match c {
            ConventionArg::Code => Convention::Code,
            ConventionArg::Paper => Convention::Paper,
        }
    }
}

/// `--embedding` (`qcreep_backends::layers::Embedding`).
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum EmbeddingArg {
    Eigh,
    EighTensor,
    Taylor,
}

impl From<EmbeddingArg> for Embedding {
    fn from(e: EmbeddingArg) -> Self {
        match e {
            EmbeddingArg::Eigh => Embedding::Eigh,
            EmbeddingArg::EighTensor => Embedding::EighTensor,
            EmbeddingArg::Taylor => Embedding::Taylor,
        }
    }
}

/// `--expm` (`qcreep_backends::layers::Expm`).
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum ExpmArg {
    Eigh,
    EighFaer,
    Taylor,
}

impl From<ExpmArg> for Expm {
    fn from(e: ExpmArg) -> Self {
        match e {
            ExpmArg::Eigh => Expm::Eigh,
            ExpmArg::EighFaer => Expm::EighFaer,
            ExpmArg::Taylor => Expm::Taylor,
        }
    }
}

/// `--conv` (`qcreep_backends::layers::ConvPath`).
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum ConvArg {
    Collapsed,
    Burn,
    Gemm,
}

impl From<ConvArg> for ConvPath {
    fn from(c: ConvArg) -> Self {
        match c {
            ConvArg::Collapsed => ConvPath::Collapsed,
            ConvArg::Burn => ConvPath::Burn,
            ConvArg::Gemm => ConvPath::Gemm,
        }
    }
}

/// The quantum primitives and convolution path, shared by `train` and `bench step`.
#[derive(clap::Args, Clone)]
pub(crate) struct PrimitiveArgs {
    /// Data embedding of the level-2 head: eigh (host eigendecomposition, the re-upload loop on
    /// the host with a hand-written adjoint), eigh-tensor (the same factors, the loop in device
    /// tensors) or taylor (device-resident series).
    #[arg(long, value_enum, default_value = qcreep_backends::layers::DEFAULT_EMBEDDING.name())]
    embedding: EmbeddingArg,
    /// SU(N) exponential: eigh (Hermitian eigendecomposition; for drifted complex parameters a
    /// general one, Newton refinement then faer's solver, Taylor for nearly defective ones),
    /// eigh-faer (faer's general solver for every drifted generator) or taylor.
    #[arg(long, value_enum, default_value = qcreep_backends::layers::DEFAULT_EXPM.name())]
    expm: ExpmArg,
    /// 3×3 convolutions: collapsed (levels 0/1: the linear network as one affine map, the head
    /// pushed back through the adjoint convolutions; level 2: the two feature layers composed into
    /// one 5×5 convolution of the image), burn (the device's conv2d per image, layer by layer) or
    /// gemm (im2col + batched GEMM, layer by layer).
    #[arg(long, value_enum, default_value = qcreep_backends::layers::DEFAULT_CONV.name())]
    conv: ConvArg,
}

impl PrimitiveArgs {
    /// The options, as the library names them.
    pub(crate) fn options(&self) -> (Embedding, Expm, ConvPath) {
        (self.embedding.into(), self.expm.into(), self.conv.into())
    }
}

/// `--device NAME` as a device of the catalogue (clap reports an unknown one, exit 2).
pub(crate) fn device(s: &str) -> Result<qcreep_backends::DeviceName, String> {
    qcreep_backends::DeviceName::parse(s).map_err(|e| e.to_string())
}

/// `--dtype f32|f64` as a precision (clap reports another, exit 2).
pub(crate) fn dtype(s: &str) -> Result<qcreep_backends::Precision, String> {
    qcreep_backends::Precision::parse(s).map_err(|e| e.to_string())
}
