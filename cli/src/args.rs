//! Arguments shared by several subcommands (`eval`, `diff`, `train`, `bench step`): the level-2
//! convention and the choice of quantum primitives.
use clap::ValueEnum;
use qcreep_backends::layers::Convention;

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

/// The quantum primitives and convolution path, shared by `train` and `bench step`.
#[derive(clap::Args, Clone)]
pub(crate) struct PrimitiveArgs {
    /// Data embedding of the level-2 head: eigh (host eigendecomposition, analytic backward) or
    /// taylor (device-resident series).
    #[arg(long, default_value = qcreep_backends::layers::DEFAULT_EMBEDDING)]
    pub embedding: String,
    /// SU(N) exponential: eigh (Hermitian eigendecomposition; for drifted complex parameters a
    /// general one, Newton refinement then faer's solver, Taylor for nearly defective ones),
    /// eigh-faer (faer's general solver for every drifted generator) or taylor.
    #[arg(long, default_value = qcreep_backends::layers::DEFAULT_EXPM)]
    pub expm: String,
    /// 3×3 convolutions: collapsed (levels 0/1: the linear network as one affine map, the head
    /// pushed back through the adjoint convolutions; level 2: the two feature layers composed into
    /// one 5×5 convolution of the image), burn (the device's conv2d per image, layer by layer) or
    /// gemm (im2col + batched GEMM, layer by layer).
    #[arg(long, default_value = qcreep_backends::layers::DEFAULT_CONV)]
    pub conv: String,
}

