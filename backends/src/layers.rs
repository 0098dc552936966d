//! The HybridNet layers as Burn modules, device-agnostic: classical [`Conv3x3`] and [`Linear`],
//! and the quantum [`FlippedQuanv3x3`] and [`DataReUploadingLinear`].
//!
//! The quantum primitives come from [`Primitives`], so that a faster exponential, Pauli
//! transform or data embedding slots in without touching the layers.
use crate::complex::CTensor;
use crate::expm::{TaylorExp, TaylorRealEmbedding};
use crate::primitives::{DataEmbedding, ExpPrecision, MatrixExp};
use crate::pauli::{ButterflyWht, PauliTransform};
use burn::module::{Module, Param};
use burn::tensor::module::{conv2d, unfold4d};
use burn::tensor::ops::{ConvOptions, UnfoldOptions};
use burn::tensor::Tensor;
use std::sync::Arc;

/// How FlippedQuanv3x3 is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum QuanvPath {
    /// An ordinary conv2d with the derived kernel `K[o,c,j,k] = Re(conj φ_j φ_k)/C_in` (docs/spec.md §3).
    Fast,
    /// The observable `O(x) = (M + Mᵀ)/2` built for every patch and `Re⟨φ|O|φ⟩` evaluated.
    Literal,
}

/// Which embedding and readout the DataReUploadingLinear follows (docs/spec.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Convention {
    /// `W = expm(−i H_M/(2L))`, readout `⟨ψ|(P_k ⊗ I_8)|ψ⟩`.
    Paper,
    /// `W = expm(+i H_M/L)`, readout `|ψ_k|²` (the authors' code).
    Code,
}

/// `name()`, `ALL`, `FromStr` and `Display` for an option enum, by the names users type and
/// files hold (`metrics.json`, study files): one list, so the three cannot disagree.
macro_rules! named_options {
    ($ty:ident, $what:literal, [$($variant:ident => $name:literal),+ $(,)?]) => {
        impl $ty {
            /// Every option, in the order the help lists them.
            pub const ALL: &'static [$ty] = &[$($ty::$variant),+];

            /// The name users type and files hold.
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),+
                }
            }
        }

        impl std::str::FromStr for $ty {
            type Err = crate::BackendError;

            fn from_str(s: &str) -> Result<Self, Self::Err> {
                Self::ALL.iter().copied().find(|o| o.name() == s).ok_or_else(|| {
                    let names: Vec<&str> = Self::ALL.iter().map(|o| o.name()).collect();
                    crate::BackendError::format($what, format!("expected one of {}, found {s:?}", names.join(", ")))
                })
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

named_options!(Convention, "convention", [Code => "code", Paper => "paper"]);

impl Convention {
    /// `s` in `W = expm(i s H_M)`.
    pub fn embedding_scale(self, layers: usize) -> f64 {
        match self {
            Convention::Paper => -0.5 / layers as f64,
            Convention::Code => 1.0 / layers as f64,
        }
    }
}

/// The quantum primitives a model uses.
#[derive(Clone, Debug)]
pub struct Primitives {
    /// `exp(A)` for SU(N).
    pub expm: Arc<dyn MatrixExp>,
    /// `Σ θ_j G_j`.
    pub pauli: Arc<dyn PauliTransform>,
    /// `exp(i s H)` for the data.
    pub embed: Arc<dyn DataEmbedding>,
    /// How quanv is evaluated.
    pub quanv: QuanvPath,
    /// How the 3×3 convolutions are computed.
    pub conv: ConvPath,
}

/// The data embedding of the level-2 head (`--embedding`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Embedding {
    /// Host eigendecomposition, and the whole re-upload loop on the host with a hand-written
    /// adjoint ([`crate::hostdru`]; the default).
    Eigh,
    /// The same factors, the loop in device tensors, the Daleckii–Krein adjoint deferred
    /// ([`crate::eigen`]).
    EighTensor,
    /// Device-resident Taylor series (float64 on the device for float32 models).
    Taylor,
}

named_options!(Embedding, "embedding", [Eigh => "eigh", EighTensor => "eigh-tensor", Taylor => "taylor"]);

/// The SU(N) exponential (`--expm`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Expm {
    /// A Hermitian eigendecomposition on the host for real parameters; for drifted complex ones
    /// a general eigendecomposition, by Newton refinement from the Hermitian part's eigenvectors
    /// and faer's general solver where that declines, and Taylor for nearly defective ones (the
    /// default).
    Eigh,
    /// The same with faer's general solver for every drifted generator, to diff and benchmark
    /// against.
    EighFaer,
    /// The Taylor series with scaling and squaring.
    Taylor,
}

named_options!(Expm, "expm", [Eigh => "eigh", EighFaer => "eigh-faer", Taylor => "taylor"]);

impl Default for Primitives {
    fn default() -> Self {
        Self::new(DEFAULT_EMBEDDING, DEFAULT_EXPM, DEFAULT_CONV)
    }
}

/// The default data embedding.
pub const DEFAULT_EMBEDDING: Embedding = Embedding::Eigh;

/// The default SU(N) exponential.
pub const DEFAULT_EXPM: Expm = Expm::Eigh;

/// The default convolution path (chosen by `qcreep bench step`, see bench/README.md).
pub const DEFAULT_CONV: ConvPath = ConvPath::Collapsed;

impl Primitives {
    /// The Taylor-series primitives everywhere (the device-resident path: wgpu, cuda).
    pub fn taylor() -> Self {
        Self::new(Embedding::Taylor, Expm::Taylor, DEFAULT_CONV)
    }

    /// Whether a level-0/1 step of a model with these primitives runs on the host from its host
    /// parameters ([`crate::hostaffine::HostModel`]; real parameters also needed, which
    /// `HostModel::new` checks): the collapsed affine map, and at level 1 an exponential taken
    /// by a host eigendecomposition ([`crate::primitives::MatrixExp::hermitian_on_host`]).
    pub fn affine_on_host(&self, level: u8) -> bool {
        level <= 1 && self.conv == ConvPath::Collapsed && (level == 0 || self.expm.hermitian_on_host())
    }

    /// The primitives these options name.
    pub fn new(embedding: Embedding, expm: Expm, conv: ConvPath) -> Self {
        let taylor = TaylorExp { precision: ExpPrecision::PromoteF64 };
        let embed: Arc<dyn DataEmbedding> = match embedding {
            Embedding::Eigh => Arc::new(crate::hostdru::EighHostLoop),
            Embedding::EighTensor => Arc::new(crate::eigen::EighEmbedding),
            Embedding::Taylor => Arc::new(TaylorRealEmbedding { precision: ExpPrecision::PromoteF64 }),
        };
        let expm: Arc<dyn MatrixExp> = match expm {
            Expm::Eigh => Arc::new(crate::eigen::EighExp { fallback: taylor, general: crate::eigen::GeneralEig::NewtonThenFaer }),
            Expm::EighFaer => Arc::new(crate::eigen::EighExp { fallback: taylor, general: crate::eigen::GeneralEig::Faer }),
            Expm::Taylor => Arc::new(taylor),
        };
        Self { expm, pauli: Arc::new(ButterflyWht), embed, quanv: QuanvPath::Fast, conv }
    }
}

/// How a 3×3 convolution (Conv2d, and FlippedQuanv3x3 with its derived kernel) is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ConvPath {
    /// Burn's `conv2d` of the device.
    Burn,
    /// The 9 shifted views stacked (im2col, `(B, 9·C_in, L)`) and one batched matrix product with
    /// the kernel `(C_out, 9·C_in)`: the device's GEMM does the work, forward and backward.
    Gemm,
    /// Levels 0 and 1 (a linear head): the feature stack has no activation, so the whole network
    /// is one affine map of the image. It is evaluated as such: the head's rows are pushed back
    /// through the adjoint convolutions (`conv_transpose2d`, 10 "images" instead of B), and the
    /// logits are one `(B, C·H·W) × (C·H·W, 10)` product plus the propagated biases. Exact (a
    /// reordering of the same sums); see [`crate::model::HybridNet::forward`]. At level 2 (whose
    /// head is not linear) the two feature layers are composed into one 5×5 convolution of the
    /// image ([`crate::model::HybridNet::features_composed`]). A single layer uses Burn's
    /// `conv2d`, except for an untracked input with at most 3 channels (the images), which goes
    /// through [`im2col_images`].
    Collapsed,
}

named_options!(ConvPath, "conv", [Collapsed => "collapsed", Burn => "burn", Gemm => "gemm"]);

/// 3×3 cross-correlation, stride 1, no padding ([`conv_square`] with a 3×3 kernel).
///
/// # Shapes
/// `x (B, C_in, H, W)`, `w (C_out, C_in, 3, 3)`, `bias (C_out)` → `(B, C_out, H−2, W−2)`.
pub fn conv3x3(path: ConvPath, x: Tensor<4>, w: Tensor<4>, bias: Tensor<1>) -> Tensor<4> {
    conv_square(path, x, w, bias)
}

/// Square-kernel (`k × k`) cross-correlation, stride 1, no padding, by `path`.
///
/// An untracked input with at most 3 channels (the images entering the first layer, or the
/// composed 5×5 feature stack of level 2: only the weight gradient is needed) goes through
/// [`im2col_images`] under [`ConvPath::Collapsed`]: faster than Burn's conv2d for the first 3×3
/// layer's forward + weight gradient at batch 200 (flex, 1 → 32 channels, 32×32; `qcreep bench
/// step --conv burn` against the default, (docs/performance.md, "Design numbers")).
///
/// # Shapes
/// `x (B, C_in, H, W)`, `w (C_out, C_in, k, k)`, `bias (C_out)` → `(B, C_out, H−k+1, W−k+1)`.
pub fn conv_square(path: ConvPath, x: Tensor<4>, w: Tensor<4>, bias: Tensor<1>) -> Tensor<4> {
    match path {
        ConvPath::Collapsed if !x.is_tracked() && x.dims()[1] <= 3 => im2col_images(x, w, bias),
        ConvPath::Burn | ConvPath::Collapsed => conv2d(x, w, Some(bias), ConvOptions::new([1, 1], [0, 0], [1, 1], 1)),
        ConvPath::Gemm => {
            let [b, c, h, wd] = x.dims();
            let [co, _, kk, _] = w.dims();
            let (ho, wo) = (h - kk + 1, wd - kk + 1);
            let mut views = Vec::with_capacity(kk * kk);
            for j in 0..kk {
                for k in 0..kk {
                    views.push(x.clone().slice([0..b, 0..c, j..j + ho, k..k + wo]));
                }
            }
            // (B, C, k², Ho, Wo): row (c, j, k) matches the kernel's (C_in, k, k) flattening.
            let cols = Tensor::stack::<5>(views, 2).reshape([b, c * kk * kk, ho * wo]);
            let kmat = w.reshape([1, co, c * kk * kk]).expand([b, co, c * kk * kk]);
            let y = kmat.matmul(cols).reshape([b, co, ho, wo]);
            y + bias.reshape([1, co, 1, 1])
        }
    }
}

/// Square-kernel cross-correlation of images that need no gradient, as one GEMM: the `k²` shifted
/// views of the channel-major images are stacked into `(C_in·k², B·Ho·Wo)` and the kernel
/// `(C_out, C_in·k²)` meets the whole batch in a single product (the weight gradient is then one
/// product too, `Ȳ·colsᵀ`); nothing is scattered back through the views.
///
/// Multiply–adds: `B·C_out·C_in·k²·Ho·Wo`, as direct convolution.
///
/// # Shapes
/// `x (B, C_in, H, W)`, `w (C_out, C_in, k, k)`, `bias (C_out)` → `(B, C_out, H−k+1, W−k+1)`.
pub fn im2col_images(x: Tensor<4>, w: Tensor<4>, bias: Tensor<1>) -> Tensor<4> {
    let [b, c, h, wd] = x.dims();
    let [co, _, kk, _] = w.dims();
    let (ho, wo) = (h - kk + 1, wd - kk + 1);
    let xc = x.swap_dims(0, 1); // (C, B, H, W)
    let mut views = Vec::with_capacity(kk * kk);
    for j in 0..kk {
        for k in 0..kk {
            views.push(xc.clone().slice([0..c, 0..b, j..j + ho, k..k + wo]));
        }
    }
    // (C, k², B, Ho, Wo): row (c, j, k) matches the kernel's (C_in, k, k) flattening.
    let cols = Tensor::stack::<5>(views, 1).reshape([c * kk * kk, b * ho * wo]);
    let y = w.reshape([co, c * kk * kk]).matmul(cols) + bias.reshape([co, 1]);
    y.reshape([co, b, ho, wo]).swap_dims(0, 1)
}

/// Conv2d 3×3, stride 1, no padding (cross-correlation, PyTorch layout).
#[derive(Module, Debug)]
pub struct Conv3x3 {
    /// `(C_out, C_in, 3, 3)`.
    pub weight: Param<Tensor<4>>,
    /// `(C_out,)`.
    pub bias: Param<Tensor<1>>,
    /// How it is computed.
    #[module(skip)]
    pub path: ConvPath,
}

impl Conv3x3 {
    /// # Shapes
    /// `(B, C_in, H, W)` → `(B, C_out, H−2, W−2)`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        conv3x3(self.path, x, self.weight.val(), self.bias.val())
    }
}

/// Linear layer, PyTorch layout.
#[derive(Module, Debug)]
pub struct Linear {
    /// `(out, in)`.
    pub weight: Param<Tensor<2>>,
    /// `(out,)`.
    pub bias: Param<Tensor<1>>,
}

impl Linear {
    /// # Shapes
    /// `(B, in)` → `(B, out)`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.weight.val().transpose()) + self.bias.val().unsqueeze::<2>()
    }
}

/// FlippedQuanv3x3 (docs/spec.md §3): `y[o] = (1/C_in) Σ_c Re⟨φ_oc|O(patch_c)|φ_oc⟩ + bias[o]`.
#[derive(Module, Debug)]
pub struct FlippedQuanv3x3 {
    /// `Re θ`, `(C_out, C_in, 15)`.
    pub theta_re: Param<Tensor<3>>,
    /// `Im θ` in the complex-parameter mode.
    pub theta_im: Option<Param<Tensor<3>>>,
    /// `Re bias`, `(C_out, 1)`.
    pub bias_re: Param<Tensor<2>>,
    /// `Im bias` in the complex-parameter mode (ignored by the forward pass, as in PyTorch).
    pub bias_im: Option<Param<Tensor<2>>>,
    /// The primitives.
    #[module(skip)]
    pub prims: Primitives,
}

impl FlippedQuanv3x3 {
    /// The states `φ_oc = SU(4)(θ_oc)|00⟩`.
    ///
    /// # Shapes
    /// → `(C_out·C_in, 4)` complex.
    pub fn states(&self) -> CTensor<2> {
        let [co, ci, p] = self.theta_re.dims();
        let re = self.theta_re.val().reshape([co * ci, p]);
        let im = match &self.theta_im {
            Some(t) => t.val().reshape([co * ci, p]),
            None => re.zeros_like(),
        };
        let g = co * ci;
        let h = self.prims.pauli.generator(CTensor::new(re, im), 2);
        let u = self.prims.expm.expm(h.mul_i());
        u.map(|t| t.slice([0..g, 0..4, 0..1]).reshape([g, 4]))
    }

    /// The equivalent conv2d kernel `K[o, c, j, k] = Re(conj φ_j φ_k)/C_in`, `j, k < 3`.
    ///
    /// # Shapes
    /// → `(C_out, C_in, 3, 3)`.
    pub fn kernel(&self) -> Tensor<4> {
        let [co, ci, _] = self.theta_re.dims();
        let g = co * ci;
        let phi = self.states().map(|t| t.slice([0..g, 0..3]));
        let outer = |t: Tensor<2>| t.clone().unsqueeze_dim::<3>(2) * t.unsqueeze_dim::<3>(1);
        let k = outer(phi.re) + outer(phi.im);
        // `mul_scalar(1/x)`, never `div_scalar(x)` on a tracked tensor: Burn 0.22.1's autodiff
        // takes the reciprocal of the scalar in f32 in div_scalar's backward, a 3e-8 relative
        // error in every f64 gradient behind it (found by conformance `grad.level1` on f64).
        k.reshape([co, ci, 3, 3]).mul_scalar(1.0 / ci as f64)
    }

    /// # Shapes
    /// `(B, C_in, H, W)` → `(B, C_out, H−2, W−2)`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        match self.prims.quanv {
            QuanvPath::Fast => self.forward_fast(x),
            QuanvPath::Literal => self.forward_literal(x),
        }
    }

    /// The layer as the affine map it is: the derived kernel and the bias actually added.
    ///
    /// # Shapes
    /// → `(C_out, C_in, 3, 3)`, `(C_out,)`.
    pub fn affine(&self) -> (Tensor<4>, Tensor<1>) {
        let [co, _] = self.bias_re.dims();
        (self.kernel(), self.bias_re.val().reshape([co]))
    }

    /// conv2d with the derived kernel.
    pub fn forward_fast(&self, x: Tensor<4>) -> Tensor<4> {
        let (k, bias) = self.affine();
        conv3x3(self.prims.conv, x, k, bias)
    }

    /// The observable `O(x) = (M + Mᵀ)/2` of every 3×3 patch, `M` zero-padded to 4×4.
    ///
    /// # Shapes
    /// `(B, C_in, H, W)` → `(B, C_in, (H−2)(W−2), 4, 4)`.
    pub fn observables(x: Tensor<4>) -> Tensor<5> {
        let [b, ci, h, w] = x.dims();
        let l = (h - 2) * (w - 2);
        let patches = unfold4d(x, [3, 3], UnfoldOptions::new([1, 1], [0, 0], [1, 1]));
        // (B, C_in·9, L) → (B, C_in, L, 3, 3)
        let m = patches.reshape([b, ci, 3, 3, l]).permute([0, 1, 4, 2, 3]);
        let dev = m.device();
        let dtype = m.dtype();
        let m = Tensor::cat(vec![m, Tensor::zeros([b, ci, l, 3, 1], (&dev, dtype))], 4);
        let m = Tensor::cat(vec![m, Tensor::zeros([b, ci, l, 1, 4], (&dev, dtype))], 3);
        (m.clone() + m.swap_dims(3, 4)).mul_scalar(0.5)
    }

    /// The observable of every patch, and `Re⟨φ|O|φ⟩` evaluated for it.
    pub fn forward_literal(&self, x: Tensor<4>) -> Tensor<4> {
        let [b, ci, h, w] = x.dims();
        let [co, _, _] = self.theta_re.dims();
        let (ho, wo) = (h - 2, w - 2);
        let l = ho * wo;
        let obs = Self::observables(x);
        let phi = self.states(); // (C_out·C_in, 4)
        let mut outs = Vec::with_capacity(co);
        for o in 0..co {
            let p = phi.clone().map(|t| t.slice([o * ci..(o + 1) * ci, 0..4]));
            // Re⟨φ|O|φ⟩ = φ_reᵀ O φ_re + φ_imᵀ O φ_im (O real symmetric).
            let quad = |v: Tensor<2>| {
                let col = v.clone().reshape([1, ci, 1, 1, 4]);
                let ov = (obs.clone() * col).sum_dim(4); // (B, C_in, L, 4, 1)
                let row = v.reshape([1, ci, 1, 4, 1]);
                (ov * row).sum_dim(3).reshape([b, ci, l])
            };
            let f = quad(p.re) + quad(p.im);
            outs.push(f.sum_dim(1).mul_scalar(1.0 / ci as f64)); // (B, 1, L)
        }
        let y = Tensor::cat(outs, 1).reshape([b, co, ho, wo]);
        y + self.bias_re.val().reshape([1, co, 1, 1])
    }
}

/// DataReUploadingLinear (docs/spec.md §4): `ψ ← SU(2^n)(ω_i)·(W·ψ)`, `L` times, then the readout.
#[derive(Module, Debug)]
pub struct DataReUploadingLinear {
    /// `Re ω`, `(L, 4^n − 1)`.
    pub omega_re: Param<Tensor<2>>,
    /// `Im ω` in the complex-parameter mode.
    pub omega_im: Option<Param<Tensor<2>>>,
    /// `Re bias`, `(K,)`.
    pub bias_re: Param<Tensor<1>>,
    /// `Im bias` in the complex-parameter mode (ignored, as in PyTorch).
    pub bias_im: Option<Param<Tensor<1>>>,
    /// The learnable output scale `s`, `(1,)`, of the readout-scale control (`z = s·p + b`,
    /// state-dict key `layers.3.scale`); `None` in the authors' model (`s = 1`).
    pub scale: Option<Param<Tensor<1>>>,
    /// Number of qubits.
    #[module(skip)]
    pub qubits: usize,
    /// Embedding and readout convention.
    #[module(skip)]
    pub convention: Convention,
    /// The primitives.
    #[module(skip)]
    pub prims: Primitives,
}

impl DataReUploadingLinear {
    /// The `L` unitaries `SU(2^n)(ω_i)`.
    ///
    /// # Shapes
    /// → `(L, 2^n, 2^n)` complex.
    pub fn unitaries(&self) -> CTensor<3> {
        self.prims.expm.expm(self.generators().mul_i())
    }

    /// [`Self::unitaries`] untracked with their adjoint deferred
    /// ([`crate::primitives::MatrixExp::expm_deferred`]) where the exponential has one for these
    /// generators, else tracked and `None`; the root of their backward is then
    /// [`Self::unitaries_seed`].
    ///
    /// # Shapes
    /// → `(L, 2^n, 2^n)` complex.
    pub fn unitaries_deferred(&self) -> (CTensor<3>, Option<crate::factored::ExpDeferred>) {
        self.prims.expm.expm_deferred(self.generators().mul_i())
    }

    /// The root whose backward carries the unitaries' cotangent `Ū` to `ω` after
    /// [`Self::unitaries_deferred`]: `Ḡ` by [`crate::factored::ExpDeferred::cotangent`], then
    /// `ω̄` by the host adjoint of the Pauli transform ([`crate::pauli::generator_adjoint`],
    /// the adjoint of either [`crate::pauli::PauliTransform`]), then `⟨ω, ω̄⟩`, so that autodiff
    /// only runs back to the parameters themselves (its backward through the transform's gathers
    /// and butterflies is a visible part of a level-2 step, (docs/performance.md, "Design numbers")). `None` when `ω` is not
    /// tracked.
    ///
    /// # Shapes
    /// `ubar (L, 2^n, 2^n)` complex.
    pub fn unitaries_seed(&self, deferred: &crate::factored::ExpDeferred, ubar: CTensor<3>) -> Option<Tensor<1>> {
        let wr = self.omega_re.val();
        let wi = self.omega_im.as_ref().map(|t| t.val());
        if !wr.is_tracked() && !wi.as_ref().is_some_and(|t| t.is_tracked()) {
            return None;
        }
        let gbar = deferred.cotangent(ubar);
        let host = |t: Tensor<3>| -> Vec<f64> { t.to_data().iter::<f64>().collect() };
        let (br, bi) = crate::pauli::generator_adjoint(&host(gbar.re), &host(gbar.im), self.qubits);
        let [l, p] = wr.dims();
        let up = |v: Vec<f64>| Tensor::<2>::from_data(burn::tensor::TensorData::new(v, [l, p]), (&wr.device(), wr.dtype()));
        let mut root = (wr.clone() * up(br)).sum();
        if let Some(wi) = wi {
            root = root + (wi * up(bi)).sum();
        }
        Some(root)
    }

    /// The generators `G_i = Σ_j ω_ij P_j` of the unitaries (`U_i = exp(i G_i)`).
    ///
    /// # Shapes
    /// → `(L, 2^n, 2^n)` complex.
    pub fn generators(&self) -> CTensor<3> {
        let re = self.omega_re.val();
        let im = match &self.omega_im {
            Some(t) => t.val(),
            None => re.zeros_like(),
        };
        self.prims.pauli.generator(CTensor::new(re, im), self.qubits)
    }

    /// `H_M = (M + Mᵀ)/2` of each input, zero-padded to `4^n` and reshaped row-major.
    ///
    /// # Shapes
    /// `(B, F)` → `(B, 2^n, 2^n)`.
    pub fn data_hamiltonian(v: Tensor<2>, qubits: usize) -> Tensor<3> {
        let [b, f] = v.dims();
        let d = 1usize << qubits;
        let v = if f < d * d {
            let pad = Tensor::zeros([b, d * d - f], (&v.device(), v.dtype()));
            Tensor::cat(vec![v, pad], 1)
        } else {
            v
        };
        let m = v.reshape([b, d, d]);
        (m.clone() + m.swap_dims(1, 2)).mul_scalar(0.5)
    }

    /// The adjoint of [`Self::data_hamiltonian`]: `∂L/∂v` from `∂L/∂H`.
    ///
    /// # Shapes
    /// `hbar (B, 2^n, 2^n)` → `(B, F)`.
    pub fn hamiltonian_cotangent(hbar: Tensor<3>, features: usize) -> Tensor<2> {
        let [b, d, _] = hbar.dims();
        let m = (hbar.clone() + hbar.swap_dims(1, 2)).mul_scalar(0.5);
        m.reshape([b, d * d]).slice([0..b, 0..features])
    }

    /// The final state `ψ_L` of every input.
    ///
    /// # Shapes
    /// `(B, F)` → `(B, 2^n)` complex.
    pub fn state(&self, v: Tensor<2>) -> CTensor<2> {
        let [layers, _] = self.omega_re.dims();
        if self.prims.embed.host_loop() && !v.is_tracked() && !self.omega_re.val().is_tracked() {
            return crate::hostdru::HostRun::forward(&v, || (self.unitaries(), ()), self.qubits, layers, self.convention.embedding_scale(layers)).0;
        }
        let w = self.prims.embed.embed(Self::data_hamiltonian(v.clone(), self.qubits), self.convention.embedding_scale(layers));
        self.reupload(v, &|psi, step| w.run(psi, layers, step))
    }

    /// The re-upload loop from `|+⟩^n`, with the embedding's loop `run`.
    fn reupload(&self, v: Tensor<2>, run: &dyn Fn(CTensor<3>, &dyn Fn(usize, CTensor<3>, bool) -> CTensor<3>) -> CTensor<3>) -> CTensor<2> {
        let [b, _] = v.dims();
        let d = 1usize << self.qubits;
        let dev = v.device();
        let dtype = v.dtype();
        let us = self.unitaries();
        let psi = CTensor::from_real(Tensor::<3>::ones([b, d, 1], (&dev, dtype)).mul_scalar(1.0 / (d as f64).sqrt()));
        let step = |i: usize, u: CTensor<3>, detached: bool| {
            let ui = us.clone().map(|t| t.slice([i..i + 1, 0..d, 0..d]).reshape([d, d]));
            let ui = if detached { ui.map(|t| t.detach()) } else { ui };
            // ψ_b ← U_i u_b for every b: (B, d) · U_iᵀ.
            let row = u.map(|t| t.reshape([b, d]));
            row.matmul(ui.transpose()).map(|t| t.reshape([b, d, 1]))
        };
        run(psi, &step).map(|t| t.reshape([b, d]))
    }

    /// The readout of the final states: `z = p + b`, or `z = s·p + b` with the output scale
    /// ([`Self::scale`]), `p` the masses of the convention.
    ///
    /// # Shapes
    /// `(B, 2^n)` complex → `(B, K)`.
    pub fn readout(&self, psi: CTensor<2>) -> Tensor<2> {
        let [b, _] = psi.re.dims();
        let d = 1usize << self.qubits;
        let [k] = self.bias_re.dims();
        let prob = psi.norm_sqr();
        let p = match self.convention {
            Convention::Code => prob.slice([0..b, 0..k]),
            Convention::Paper => prob.reshape([b, 16, d / 16]).sum_dim(2).reshape([b, 16]).slice([0..b, 0..k]),
        };
        let p = match &self.scale {
            Some(s) => p * s.val().unsqueeze::<2>(),
            None => p,
        };
        p + self.bias_re.val().unsqueeze::<2>()
    }

    /// # Shapes
    /// `(B, F)` → `(B, K)`.
    pub fn forward(&self, v: Tensor<2>) -> Tensor<2> {
        self.readout(self.state(v))
    }

    /// The forward pass with the adjoint with respect to the input deferred
    /// ([`crate::factored::Deferred`]): `v` enters as a constant (detach it first), and after the
    /// loss's backward `Deferred::adjoint` and [`Self::hamiltonian_cotangent`] give `∂L/∂v`.
    /// `None` where the embedding has no deferred adjoint, runs its loop on the host (see
    /// `HybridNet::loss_and_grads`), or `v` is not on an autodiff device.
    ///
    /// # Shapes
    /// `(B, F)` → `(B, K)`.
    pub fn forward_deferred(&self, v: Tensor<2>) -> Option<(Tensor<2>, crate::factored::Deferred)> {
        if self.prims.embed.host_loop() {
            return None;
        }
        let [layers, _] = self.omega_re.dims();
        if !v.is_autodiff() {
            return None;
        }
        let e = self.prims.embed.embed_deferred(Self::data_hamiltonian(v.clone(), self.qubits), self.convention.embedding_scale(layers))?;
        let out = std::cell::RefCell::new(None);
        let psi = self.reupload(v, &|psi, step| {
            let (psi, deferred) = e.run_deferred(psi, layers, step).expect("factors made for the deferred adjoint, on an autodiff device");
            *out.borrow_mut() = Some(deferred);
            psi
        });
        Some((self.readout(psi), out.into_inner()?))
    }
}
