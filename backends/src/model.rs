//! HybridNet (docs/spec.md §1), levels 0, 1 and 2, as one Burn module written once for every device.
use crate::layers::{Conv3x3, ConvPath, Convention, DataReUploadingLinear, FlippedQuanv3x3, Linear, Primitives};
use crate::BackendError;
use crate::complex::CTensor;
use crate::device::{Precision, PrecisionExt, host};
use qcreep_params::state::{HostArray, StateDict, validate};
use burn::module::{Module, Param};
use burn::tensor::module::conv_transpose2d;
use burn::tensor::ops::ConvTransposeOptions;
use burn::tensor::{Device, Tensor, TensorData};

/// A feature layer: Conv2d (level 0) or FlippedQuanv3x3 (levels 1, 2).
#[derive(Module, Debug)]
pub enum Feature {
    /// Classical.
    Conv(Conv3x3),
    /// Quantum.
    Quanv(FlippedQuanv3x3),
}

impl Feature {
    /// # Shapes
    /// `(B, C_in, H, W)` → `(B, C_out, H−2, W−2)`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        match self {
            Feature::Conv(c) => c.forward(x),
            Feature::Quanv(q) => q.forward(x),
        }
    }

    /// The layer as the affine map it is: the 3×3 kernel (Conv2d's weight, or FlippedQuanv3x3's
    /// derived kernel, docs/spec.md §3) and the bias actually added.
    ///
    /// # Shapes
    /// → `(C_out, C_in, 3, 3)`, `(C_out,)`.
    pub fn affine(&self) -> (Tensor<4>, Tensor<1>) {
        match self {
            Feature::Conv(c) => (c.weight.val(), c.bias.val()),
            Feature::Quanv(q) => q.affine(),
        }
    }

    /// How the layer's convolution is computed.
    pub fn conv_path(&self) -> ConvPath {
        match self {
            Feature::Conv(c) => c.path,
            Feature::Quanv(q) => q.prims.conv,
        }
    }
}

/// Where the host re-upload loop's features come from in a training step.
enum HostFeatures {
    /// Made by the feature layers, `(B, F)`, tracked.
    Tensor(Tensor<2>),
    /// To be made on the host: the images (untracked) and the composed kernel and bias
    /// ([`HybridNet::composed_affine`], tracked).
    Conv { images: Tensor<4>, kernel: Tensor<4>, bias: Tensor<1> },
}

/// The parts of a level-2 forward pass that depend only on the parameters
/// ([`HybridNet::frozen`]).
#[derive(Debug, Clone)]
pub struct Frozen {
    /// The head's unitaries `(L, 2^n, 2^n)`.
    unitaries: CTensor<3>,
    /// The same on the host, float64, row-major (re, im).
    host: [Vec<f64>; 2],
    /// The composed kernel and bias, under [`ConvPath::Collapsed`].
    composed: Option<(Tensor<4>, Tensor<1>)>,
    /// The same on the host: dims, kernel, bias.
    composed_host: Option<([usize; 4], Vec<f64>, Vec<f64>)>,
    /// How the re-upload loop applies `e^{isH}`.
    path: ForwardPath,
}

/// How a forward-only level-2 pass ([`HybridNet::states_frozen`]) applies each sample's
/// `e^{isH}` with the default `eigh` embedding and the feature stack composed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ForwardPath {
    /// A Chebyshev expansion on the tridiagonal form, no eigenvectors ([`crate::hostcheb`]; the
    /// default).
    Chebyshev,
    /// The training step's forward: the eigendecomposition and its loop ([`crate::hostdru`]).
    Eigh,
}

/// The head: Linear (levels 0, 1) or DataReUploadingLinear (level 2).
#[derive(Module, Debug)]
pub enum Head {
    /// Classical.
    Linear(Linear),
    /// Quantum.
    Dru(DataReUploadingLinear),
}

/// The hybrid network.
#[derive(Module, Debug)]
pub struct HybridNet {
    /// First feature layer (`C → 32`).
    pub layer0: Feature,
    /// Second feature layer (`32 → 16`).
    pub layer1: Feature,
    /// The head (`12544 → 10`).
    pub head: Head,
}

/// What a model is built with besides its parameters.
#[derive(Debug, Clone)]
pub struct ModelOptions {
    /// Embedding and readout convention of the head at level 2.
    pub convention: Convention,
    /// Quantum primitives.
    pub prims: Primitives,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self { convention: Convention::Code, prims: Primitives::default() }
    }
}

fn tensor<const D: usize>(a: &[f64], shape: &[usize], device: &Device, p: Precision) -> Tensor<D> {
    Tensor::from_data(TensorData::new(a.to_vec(), shape.to_vec()), (device, p.dtype()))
}

fn param<const D: usize>(a: &[f64], shape: &[usize], device: &Device, p: Precision) -> Param<Tensor<D>> {
    Param::from_tensor(tensor(a, shape, device, p))
}

impl HybridNet {
    /// The replacement level.
    pub fn level(&self) -> u8 {
        match (&self.layer0, &self.head) {
            (Feature::Conv(_), _) => 0,
            (Feature::Quanv(_), Head::Linear(_)) => 1,
            (Feature::Quanv(_), Head::Dru(_)) => 2,
        }
    }

    /// Build from a state dict (validated first) on a device, in a precision.
    pub fn from_state(
        level: u8,
        sd: &StateDict,
        device: &Device,
        precision: Precision,
        opts: &ModelOptions,
    ) -> Result<Self, BackendError> {
        validate(level, sd)?;
        if !device.supports_dtype(precision.dtype()) {
            return Err(BackendError::DtypeUnsupported { dtype: precision.name() });
        }
        let g = |k: &str| &sd[k];
        let feature = |l: usize| -> Feature {
            let w = g(&format!("layers.{l}.weight"));
            let b = g(&format!("layers.{l}.bias"));
            if level == 0 {
                Feature::Conv(Conv3x3 {
                    weight: param(&w.re, &w.shape, device, precision),
                    bias: param(&b.re, &b.shape, device, precision),
                    path: opts.prims.conv,
                })
            } else {
                Feature::Quanv(FlippedQuanv3x3 {
                    theta_re: param(&w.re, &w.shape, device, precision),
                    theta_im: w.im.as_ref().map(|im| param(im, &w.shape, device, precision)),
                    bias_re: param(&b.re, &b.shape, device, precision),
                    bias_im: b.im.as_ref().map(|im| param(im, &b.shape, device, precision)),
                    prims: opts.prims.clone(),
                })
            }
        };
        let bias = g("layers.3.bias");
        let head = if level == 2 {
            let om = g("layers.3.params");
            Head::Dru(DataReUploadingLinear {
                omega_re: param(&om.re, &om.shape, device, precision),
                omega_im: om.im.as_ref().map(|im| param(im, &om.shape, device, precision)),
                bias_re: param(&bias.re, &bias.shape, device, precision),
                bias_im: bias.im.as_ref().map(|im| param(im, &bias.shape, device, precision)),
                scale: sd.get(qcreep_params::state::READOUT_SCALE).map(|s| param(&s.re, &s.shape, device, precision)),
                qubits: 7,
                convention: opts.convention,
                prims: opts.prims.clone(),
            })
        } else {
            let w = g("layers.3.weight");
            Head::Linear(Linear {
                weight: param(&w.re, &w.shape, device, precision),
                bias: param(&bias.re, &bias.shape, device, precision),
            })
        };
        Ok(Self { layer0: feature(0), layer1: feature(1), head })
    }

    /// Forward pass.
    ///
    /// With [`ConvPath::Collapsed`] this is [`Self::forward_collapsed`] for a linear head (levels
    /// 0, 1) and the head on [`Self::features_composed`] at level 2; otherwise the layers run one
    /// after the other ([`Self::forward_traced`]).
    ///
    /// # Shapes
    /// `(B, C, 32, 32)` → `(B, 10)`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        match &self.head {
            Head::Linear(l) if self.layer0.conv_path() == ConvPath::Collapsed => self.forward_collapsed(x, l),
            Head::Dru(d) => d.forward(self.features(x).flatten(1, 3)),
            _ => self.forward_traced(x).0,
        }
    }

    /// Forward pass of a model with a linear head, as the one affine map it is.
    ///
    /// There is no activation anywhere (docs/spec.md §1), so with `F_l(x) = K_l ⋆ x + b_l` and the head
    /// `z = A·vec(F_1(F_0(x))) + a`,
    /// `z_k = ⟨F_0ᵀ F_1ᵀ A_k, x⟩ + a_k + ⟨A_k, b_1⟩ + ⟨F_1ᵀ A_k, b_0⟩`, where `A_k` is row `k`
    /// of the head seen as a `(C_1, H−4, W−4)` image and `F_lᵀ` is the adjoint convolution
    /// (`conv_transpose2d` with the same kernel). So the 10 rows are pushed back through the
    /// stack once per step, instead of every image forward through it, and the batch meets the
    /// result in one `(B, C·H·W) × (C·H·W, 10)` product. Autodiff differentiates this
    /// expression, so the gradients are those of the layered network up to rounding
    /// (conformance rows `forward.level{0,1}.layered` and `grad.level{0,1}.layered` compare
    /// both to the float64 reference).
    ///
    /// Multiply–adds per step, forward (`K = 10` outputs, kernels 3×3):
    /// `K·C_1·C_0·9·(H−4)(W−4) + K·C_0·C·9·(H−2)(W−2) + B·C·H·W·K`, independent of B except for
    /// the last term; the layered forward costs `B·(C_0·C·9·(H−2)(W−2) + C_1·C_0·9·(H−4)(W−4)
    /// + C_1(H−4)(W−4)·K)`.
    ///
    /// # Shapes
    /// `(B, C, H, W)` → `(B, K)`.
    pub fn forward_collapsed(&self, x: Tensor<4>, head: &Linear) -> Tensor<2> {
        let [b, c, h, w] = x.dims();
        let (k0, b0) = self.layer0.affine();
        let (k1, b1) = self.layer1.affine();
        let [c0, _, _, _] = k0.dims();
        let [c1, _, _, _] = k1.dims();
        let a = head.weight.val();
        let [k, _] = a.dims();
        let opts = || ConvTransposeOptions::new([1, 1], [0, 0], [0, 0], [1, 1], 1);
        let a_img = a.reshape([k, c1, h - 4, w - 4]);
        let u1 = conv_transpose2d(a_img.clone(), k1, None, opts()); // (K, C_0, H−2, W−2)
        let u0 = conv_transpose2d(u1.clone(), k0, None, opts()); // (K, C, H, W)
        // Σ over the image of each row, against the bias of the layer it meets.
        let per_channel = |t: Tensor<4>, ch: usize| t.sum_dim(3).sum_dim(2).reshape([k, ch]);
        let offset = head.bias.val()
            + per_channel(a_img, c1).matmul(b1.reshape([c1, 1])).reshape([k])
            + per_channel(u1, c0).matmul(b0.reshape([c0, 1])).reshape([k]);
        x.reshape([b, c * h * w]).matmul(u0.reshape([k, c * h * w]).transpose()) + offset.unsqueeze::<2>()
    }

    /// What a forward-only pass over many batches (a test pass) can make once: at level 2 the
    /// head's `L` unitaries, and under [`ConvPath::Collapsed`] the composed kernel and bias. A
    /// training step makes them every step because the parameters change; a scoring pass with
    /// fixed parameters made them every batch (10 SU(128) exponentials, ~5 MFLOP an image at
    /// batch 200, a fifth of the pass). `None` for a linear head.
    pub fn frozen(&self) -> Option<Frozen> {
        self.frozen_with(ForwardPath::Chebyshev)
    }

    /// [`Self::frozen`] with the loop of `path`.
    pub fn frozen_with(&self, path: ForwardPath) -> Option<Frozen> {
        let Head::Dru(d) = &self.head else { return None };
        let unitaries = d.unitaries();
        let on_host = [host(&unitaries.re), host(&unitaries.im)];
        let composed = (self.layer0.conv_path() == ConvPath::Collapsed).then(|| self.composed_affine());
        let composed_host = composed.as_ref().map(|(k, b)| (k.dims(), host(k), host(b)));
        Some(Frozen { unitaries, host: on_host, composed, composed_host, path })
    }

    /// The level-2 head's final states `ψ_L (B, 2^n)` of `x (B, C, H, W)` with the parts
    /// [`Self::frozen`] made: with the default `eigh` embedding on an untracked input, the
    /// features on the host from the images ([`crate::hostconv`]) and the re-upload loop on the
    /// host ([`crate::hostdru`]), as in a training step's forward; otherwise
    /// [`DataReUploadingLinear::state`] of [`Self::features`]. `None` for a linear head.
    pub fn states_frozen(&self, f: &Frozen, x: Tensor<4>) -> Option<CTensor<2>> {
        let Head::Dru(d) = &self.head else { return None };
        let [layers, _] = d.omega_re.dims();
        let scale = d.convention.embedding_scale(layers);
        let unitaries = || (f.unitaries.clone(), ());
        if let (ForwardPath::Chebyshev, Some(([co, c, k, _], kernel, bias))) = (f.path, &f.composed_host) {
            if d.prims.embed.host_loop() && !x.is_tracked() {
                let [b, _, h, w] = x.dims();
                let (device, dtype) = (x.device(), f.unitaries.re.dtype());
                let cv = crate::hostconv::ImageConv::new([b, *c, h, w, *co, *k], host(&x), kernel.clone(), bias.clone());
                let n = 1usize << d.qubits;
                let [pr, pi] = crate::hostcheb::forward_states(b, cv.features(), d.qubits, layers, scale, &|s, out| cv.forward_of(s, out), [&f.host[0], &f.host[1]]);
                let up = |v: Vec<f64>| Tensor::<2>::from_data(TensorData::new(v, [b, n]), (&device, dtype));
                return Some(CTensor::new(up(pr), up(pi)));
            }
        }
        Some(match &f.composed {
            Some((k, beta)) if d.prims.embed.host_loop() && !x.is_tracked() => crate::hostdru::HostRun::forward_conv(&x, k, beta, unitaries, d.qubits, layers, scale).0,
            _ => {
                let v: Tensor<2> = self.features(x).flatten(1, 3);
                if d.prims.embed.host_loop() && !v.is_tracked() {
                    crate::hostdru::HostRun::forward(&v, unitaries, d.qubits, layers, scale).0
                } else {
                    d.state(v)
                }
            }
        })
    }

    /// The two feature layers' output: [`Self::features_composed`] under [`ConvPath::Collapsed`],
    /// the layers one after the other otherwise.
    ///
    /// # Shapes
    /// `(B, C, H, W)` → `(B, C_1, H−4, W−4)`.
    pub fn features(&self, x: Tensor<4>) -> Tensor<4> {
        if self.layer0.conv_path() == ConvPath::Collapsed {
            self.features_composed(x)
        } else {
            self.layer1.forward(self.layer0.forward(x))
        }
    }

    /// The mean cross-entropy of the logits against `labels`, the logits (host, row-major) and
    /// every parameter's gradient: what a training step needs.
    ///
    /// At level 2 with the default `eigh` embedding (the re-upload loop on the host,
    /// [`crate::hostdru`]) or with `eigh-tensor` (its Daleckii–Krein adjoint deferred,
    /// [`crate::factored::Deferred`]) this runs two backward passes instead of one: the head on the
    /// detached features first, then `∂L/∂v` from the recorded cotangents, then the feature
    /// layers' (and, on the host path, the unitaries') backward seeded with it. The gradients
    /// are the same as one backward through [`Self::forward`] (which differentiates the
    /// embedding through its zero-valued Daleckii–Krein term), at a fraction of the cost
    /// (bench/README.md). Otherwise it is that one backward.
    pub fn loss_and_grads(&self, x: Tensor<4>, labels: &[usize], p: Precision) -> (f64, Vec<f64>, StateDict) {
        let device = x.device();
        let logits = match &self.head {
            Head::Dru(d) => {
                if d.prims.embed.host_loop() && self.layer0.conv_path() == ConvPath::Collapsed && !x.is_tracked() {
                    let (k, beta) = self.composed_affine();
                    if k.is_tracked() {
                        return self.loss_and_grads_host(d, HostFeatures::Conv { images: x, kernel: k, bias: beta }, labels, p);
                    }
                }
                let feats: Tensor<2> = self.features(x).flatten(1, 3);
                if feats.is_tracked() && d.prims.embed.host_loop() {
                    return self.loss_and_grads_host(d, HostFeatures::Tensor(feats), labels, p);
                }
                if feats.is_tracked() {
                    let [_, f] = feats.dims();
                    if let Some((logits, deferred)) = d.forward_deferred(feats.clone().detach()) {
                        let (loss, h, g1) = crate::loss::backward_cross_entropy(logits, labels, &device, p);
                        let vbar = DataReUploadingLinear::hamiltonian_cotangent(deferred.adjoint(&g1), f);
                        let g2 = (feats * vbar).sum().backward();
                        return (loss, h, self.grads_state_sum(&[&g1, &g2]));
                    }
                }
                // `Self::forward` on the features already made.
                d.forward(feats)
            }
            Head::Linear(l) if self.layer0.conv_path() == ConvPath::Collapsed && !x.is_tracked() => return self.loss_and_grads_affine(x, l, labels, p),
            Head::Linear(_) => self.forward(x),
        };
        let (loss, h, g) = crate::loss::backward_cross_entropy(logits, labels, &device, p);
        (loss, h, self.grads_state(&g))
    }

    /// [`Self::loss_and_grads`] of a model with a linear head (levels 0, 1) as the affine map it
    /// is, on the host ([`crate::hostaffine`]): the composed kernel and bias made on the device
    /// (tracked: level 1's are functions of θ), the logits, the loss and the closed-form gradients
    /// of the head and of the composed kernel in float64, then one backward of
    /// `⟨Kc, K̄c⟩ + ⟨β, β̄⟩` for the feature layers' parameters. The images never enter a graph.
    fn loss_and_grads_affine(&self, x: Tensor<4>, head: &Linear, labels: &[usize], p: Precision) -> (f64, Vec<f64>, StateDict) {
        let [_, c, h, w] = x.dims();
        if self.features_on_host() {
            if let Some(m) = crate::hostaffine::HostModel::new(self.level(), &self.to_state(), [c, h, w], p) {
                return m.loss_and_grads(&host(&x), labels);
            }
        }
        let (kc, beta) = self.composed_affine();
        let [c1, _, ks, _] = kc.dims();
        let [k, _] = head.weight.dims();
        let shape = crate::hostaffine::AffineShape { k, c1, c, h, w, ks };
        let map = crate::hostaffine::HostAffine::new(shape, host(&head.weight.val()), &host(&head.bias.val()), host(&kc), host(&beta));
        let images = host(&x);
        let z = map.logits(&images);
        let (loss, seed) = crate::loss::cross_entropy_host(&z, labels);
        let g = map.backward(&images, &seed);
        let device = x.device();
        let kbar = tensor::<4>(&g.kernel, &[c1, c, ks, ks], &device, p);
        let bbar = tensor::<1>(&g.bias, &[c1], &device, p);
        // Untracked (no autodiff device): no pass, every feature gradient zero.
        let grads = (kc.is_tracked() || beta.is_tracked()).then(|| ((kc * kbar).sum() + (beta * bbar).sum()).backward());
        let mut sd = self.grads_state_sum(&grads.iter().collect::<Vec<_>>());
        sd.insert("layers.3.weight".into(), HostArray { shape: vec![k, g.head_weight.len() / k], re: g.head_weight, im: None });
        sd.insert("layers.3.bias".into(), HostArray { shape: vec![k], re: g.head_bias, im: None });
        (loss, z, sd)
    }

    /// [`Self::loss_and_grads`] with the re-upload loop on the host ([`crate::hostdru`]): the
    /// head's loop and its adjoint by hand, the readout's backward by autodiff (zero-valued leaves
    /// on the final states collect `ψ̄_L`), then one backward of `Σ⟨U_i, Ū_i⟩ + ⟨v, v̄⟩` for `ω`
    /// and the feature layers. With the feature stack composed (`--conv collapsed`, the
    /// default) the host computes the features from the images itself ([`crate::hostconv`]),
    /// and the seed's feature term is `⟨K, K̄⟩ + ⟨β, β̄⟩` of the composed kernel and bias.
    fn loss_and_grads_host(&self, d: &DataReUploadingLinear, src: HostFeatures, labels: &[usize], p: Precision) -> (f64, Vec<f64>, StateDict) {
        let [layers, _] = d.omega_re.dims();
        let scale = d.convention.embedding_scale(layers);
        // The unitaries with their adjoint deferred where the exponential has one (Hermitian
        // generators, and drifted ones with well-conditioned eigenvectors), else tracked.
        let make = || d.unitaries_deferred();
        let (like, (psi, run, (us, deferred))) = match &src {
            HostFeatures::Tensor(feats) => (feats.clone(), crate::hostdru::HostRun::forward(feats, make, d.qubits, layers, scale)),
            HostFeatures::Conv { images, kernel, bias } => {
                let [co, c, k, _] = kernel.dims();
                (kernel.clone().reshape([co, c * k * k]), crate::hostdru::HostRun::forward_conv(images, kernel, bias, make, d.qubits, layers, scale))
            }
        };
        let device = like.device();
        let leaf = || psi.re.zeros_like().require_grad();
        let (er, ei) = (leaf(), leaf());
        let logits = d.readout(crate::complex::CTensor::new(psi.re.clone() + er.clone(), psi.im.clone() + ei.clone()));
        let (loss, h, g1) = crate::loss::backward_cross_entropy(logits, labels, &device, p);
        let grad = |t: &Tensor<2>| t.grad(&g1).unwrap_or_else(|| t.clone().inner().zeros_like()).inner();
        let gbar = crate::complex::CTensor::new(grad(&er), grad(&ei));
        // The backward through the unitaries needs only Ū: it runs while the host forms ∂L/∂H.
        let (fbar, gu) = run.backward(&gbar, &like, |ubar| match &deferred {
            Some(dd) => d.unitaries_seed(dd, ubar).map(|root| root.backward()),
            None => {
                let parts: Vec<Tensor<1>> = [(&us.re, ubar.re), (&us.im, ubar.im)].into_iter().filter(|(u, _)| u.is_tracked()).map(|(u, b)| (u.clone() * b).sum()).collect();
                parts.into_iter().reduce(|a, b| a + b).map(|root| root.backward())
            }
        });
        let gf = match (src, fbar) {
            (HostFeatures::Conv { kernel, bias, .. }, crate::hostdru::HostGrad::Conv { kernel: kb, bias: bb }) => ((kernel * kb).sum() + (bias * bb).sum()).backward(),
            (HostFeatures::Tensor(feats), crate::hostdru::HostGrad::Features(vbar)) => (feats * vbar).sum().backward(),
            _ => unreachable!("HostRun::backward answers in the form of its forward"),
        };
        let passes: Vec<&burn::tensor::Gradients> = [Some(&g1), gu.as_ref(), Some(&gf)].into_iter().flatten().collect();
        (loss, h, self.grads_state_sum(&passes))
    }

    /// Whether both feature layers may be evaluated and differentiated on the host in a
    /// level-0/1 step ([`crate::hostaffine::HostModel`]): Conv2d always, FlippedQuanv3x3 where
    /// its primitives say so ([`Primitives::affine_on_host`]; complex θ are then still left to
    /// the device, by `HostModel::new`).
    pub fn features_on_host(&self) -> bool {
        [&self.layer0, &self.layer1].iter().all(|f| match f {
            Feature::Conv(_) => true,
            Feature::Quanv(q) => q.prims.affine_on_host(1),
        })
    }

    /// The two feature layers as the one convolution they compose to.
    ///
    /// Both are valid (unpadded) 3×3 cross-correlations with biases and nothing between them, so
    /// `F_1(F_0(x)) = K ⋆ x + β` exactly (a reordering of the same sums), with the 5×5 kernel
    /// `K[o, c, a+i, b+j] = Σ_m K_1[o, m, i, j]·K_0[m, c, a, b]` (one `conv_transpose2d` of the
    /// kernels, a few thousand multiply–adds) and `β[o] = b_1[o] + Σ_{m,i,j} K_1[o, m, i, j]·b_0[m]`.
    /// The images then meet a `C_1 × C·25` kernel instead of a `C_0 × C·9` one followed by a
    /// `C_1 × C_0·9` one: multiply–adds per image `C_1·C·25·(H−4)(W−4)` (0.31 M at C = 1, H = W = 32) instead of `C_0·C·9·(H−2)(W−2) + C_1·C_0·9·(H−4)(W−4)` (3.87 M), and
    /// the backward needs no gradient with respect to the intermediate feature map. Autodiff
    /// differentiates the composition, so the gradients of both layers' kernels (and through them
    /// of θ) are those of the layered network up to rounding (`backends/tests/collapsed.rs`;
    /// conformance `forward/grad.level2` against `.layered`).
    ///
    /// # Shapes
    /// `(B, C, H, W)` → `(B, C_1, H−4, W−4)`.
    pub fn features_composed(&self, x: Tensor<4>) -> Tensor<4> {
        let (k, beta) = self.composed_affine();
        crate::layers::conv_square(self.layer0.conv_path(), x, k, beta)
    }

    /// The composed kernel `K (C_1, C, 5, 5)` and bias `β (C_1)` of [`Self::features_composed`].
    pub fn composed_affine(&self) -> (Tensor<4>, Tensor<1>) {
        let (k0, b0) = self.layer0.affine();
        let (k1, b1) = self.layer1.affine();
        let [c0, _, _, _] = k0.dims();
        let [c1, _, _, _] = k1.dims();
        let opts = ConvTransposeOptions::new([1, 1], [0, 0], [0, 0], [1, 1], 1);
        // out[c, o, a+i, b+j] = Σ_m in[c, m, a, b]·w[m, o, i, j], in = K_0 as (C, C_0, 3, 3),
        // w = K_1 as (C_0, C_1, 3, 3).
        let k = conv_transpose2d(k0.swap_dims(0, 1), k1.clone().swap_dims(0, 1), None, opts).swap_dims(0, 1);
        let beta = b1 + k1.sum_dim(3).sum_dim(2).reshape([c1, c0]).matmul(b0.reshape([c0, 1])).reshape([c1]);
        (k, beta)
    }

    /// Forward pass keeping every layer's output, flattened to `(B, ·)`:
    /// `layers.0`, `layers.1`, `flatten`, `layers.3`.
    pub fn forward_traced(&self, x: Tensor<4>) -> (Tensor<2>, Vec<(String, Tensor<2>)>) {
        let [b, _, _, _] = x.dims();
        let y0 = self.layer0.forward(x);
        let y1 = self.layer1.forward(y0.clone());
        let flat: Tensor<2> = y1.clone().flatten(1, 3);
        let out = match &self.head {
            Head::Linear(l) => l.forward(flat.clone()),
            Head::Dru(d) => d.forward(flat.clone()),
        };
        let acts = vec![
            ("layers.0".to_string(), y0.reshape([b as i64, -1])),
            ("layers.1".to_string(), y1.reshape([b as i64, -1])),
            ("flatten".to_string(), flat),
            ("layers.3".to_string(), out.clone()),
        ];
        (out, acts)
    }

    /// Every parameter by state-dict name: `(name, real part, imaginary part)`.
    fn named(&self) -> Vec<(String, PRef<'_>, Option<PRef<'_>>)> {
        let mut v = Vec::new();
        for (l, f) in [&self.layer0, &self.layer1].into_iter().enumerate() {
            match f {
                Feature::Conv(c) => {
                    v.push((format!("layers.{l}.weight"), PRef::T4(&c.weight), None));
                    v.push((format!("layers.{l}.bias"), PRef::T1(&c.bias), None));
                }
                Feature::Quanv(q) => {
                    v.push((format!("layers.{l}.weight"), PRef::T3(&q.theta_re), q.theta_im.as_ref().map(PRef::T3)));
                    v.push((format!("layers.{l}.bias"), PRef::T2(&q.bias_re), q.bias_im.as_ref().map(PRef::T2)));
                }
            }
        }
        match &self.head {
            Head::Linear(h) => {
                v.push(("layers.3.weight".into(), PRef::T2(&h.weight), None));
                v.push(("layers.3.bias".into(), PRef::T1(&h.bias), None));
            }
            Head::Dru(d) => {
                v.push(("layers.3.params".into(), PRef::T2(&d.omega_re), d.omega_im.as_ref().map(PRef::T2)));
                v.push(("layers.3.bias".into(), PRef::T1(&d.bias_re), d.bias_im.as_ref().map(PRef::T1)));
                if let Some(s) = &d.scale {
                    v.push((qcreep_params::state::READOUT_SCALE.into(), PRef::T1(s), None));
                }
            }
        }
        v
    }

    /// The parameters as a host state dict.
    pub fn to_state(&self) -> StateDict {
        self.named()
            .into_iter()
            .map(|(k, re, im)| (k, HostArray { shape: re.shape(), re: re.host(), im: im.map(|t| t.host()) }))
            .collect()
    }

    /// Gradients by state-dict name from a backward pass; complex parameters get `∂L/∂Im` as
    /// their imaginary part (zero where the model ignores the parameter, as for a bias's).
    pub fn grads_state(&self, grads: &burn::tensor::Gradients) -> StateDict {
        self.grads_state_sum(&[grads])
    }

    /// [`Self::grads_state`] of several backward passes over disjoint parts of the model (the
    /// two-pass training path of [`Self::loss_and_grads`]), each parameter's gradients summed.
    pub fn grads_state_sum(&self, passes: &[&burn::tensor::Gradients]) -> StateDict {
        let sum = |p: &PRef<'_>, n: usize| {
            passes.iter().filter_map(|g| p.grad(g)).fold(vec![0.0; n], |mut acc, g| {
                acc.iter_mut().zip(&g).for_each(|(a, x)| *a += x);
                acc
            })
        };
        self.named()
            .into_iter()
            .map(|(k, re, im)| {
                let shape = re.shape();
                let n = shape.iter().product();
                let gre = sum(&re, n);
                let gim = im.map(|t| sum(&t, n));
                (k, HostArray { shape, re: gre, im: gim })
            })
            .collect()
    }
}

/// A parameter of any rank.
enum PRef<'a> {
    T1(&'a Param<Tensor<1>>),
    T2(&'a Param<Tensor<2>>),
    T3(&'a Param<Tensor<3>>),
    T4(&'a Param<Tensor<4>>),
}

impl PRef<'_> {
    fn shape(&self) -> Vec<usize> {
        match self {
            PRef::T1(p) => p.dims().to_vec(),
            PRef::T2(p) => p.dims().to_vec(),
            PRef::T3(p) => p.dims().to_vec(),
            PRef::T4(p) => p.dims().to_vec(),
        }
    }
    fn host(&self) -> Vec<f64> {
        match self {
            PRef::T1(p) => host(&p.val()),
            PRef::T2(p) => host(&p.val()),
            PRef::T3(p) => host(&p.val()),
            PRef::T4(p) => host(&p.val()),
        }
    }
    fn grad(&self, g: &burn::tensor::Gradients) -> Option<Vec<f64>> {
        match self {
            PRef::T1(p) => p.grad(g).map(|t| host(&t)),
            PRef::T2(p) => p.grad(g).map(|t| host(&t)),
            PRef::T3(p) => p.grad(g).map(|t| host(&t)),
            PRef::T4(p) => p.grad(g).map(|t| host(&t)),
        }
    }
}

