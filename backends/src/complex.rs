//! Complex tensors as `(re, im)` pairs of real Burn tensors.
use burn::tensor::Tensor;

/// A complex tensor stored as two real tensors of the same shape and dtype.
#[derive(Clone, Debug)]
pub struct CTensor<const D: usize> {
    /// Real part.
    pub re: Tensor<D>,
    /// Imaginary part.
    pub im: Tensor<D>,
}

impl<const D: usize> CTensor<D> {
    /// From parts.
    pub fn new(re: Tensor<D>, im: Tensor<D>) -> Self {
        Self { re, im }
    }

    /// A real tensor with zero imaginary part.
    pub fn from_real(re: Tensor<D>) -> Self {
        let im = re.zeros_like();
        Self { re, im }
    }

    /// `self + o`.
    pub fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.im + o.im)
    }

    /// `self − o`.
    pub fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.im - o.im)
    }

    /// `self · s` for a real scalar.
    pub fn scale(self, s: f64) -> Self {
        Self::new(self.re.mul_scalar(s), self.im.mul_scalar(s))
    }

    /// `self · (a + ib)` for a complex scalar.
    pub fn scale_c(self, a: f64, b: f64) -> Self {
        let re = self.re.clone().mul_scalar(a) - self.im.clone().mul_scalar(b);
        let im = self.re.mul_scalar(b) + self.im.mul_scalar(a);
        Self::new(re, im)
    }

    /// `i · self`.
    pub fn mul_i(self) -> Self {
        Self::new(self.im.neg(), self.re)
    }

    /// Complex conjugate.
    pub fn conj(self) -> Self {
        Self::new(self.re, self.im.neg())
    }

    /// Elementwise product.
    pub fn mul(self, o: Self) -> Self {
        let re = self.re.clone() * o.re.clone() - self.im.clone() * o.im.clone();
        let im = self.re * o.im + self.im * o.re;
        Self::new(re, im)
    }

    /// Elementwise product with a real tensor.
    pub fn mul_real(self, o: Tensor<D>) -> Self {
        Self::new(self.re * o.clone(), self.im * o)
    }

    /// Matrix product over the last two dimensions (four real products).
    pub fn matmul(self, o: Self) -> Self {
        let re = self.re.clone().matmul(o.re.clone()) - self.im.clone().matmul(o.im.clone());
        let im = self.re.matmul(o.im) + self.im.matmul(o.re);
        Self::new(re, im)
    }

    /// Matrix product with a real right factor (two real products).
    pub fn matmul_real(self, o: Tensor<D>) -> Self {
        Self::new(self.re.matmul(o.clone()), self.im.matmul(o))
    }

    /// Swap the last two dimensions.
    pub fn transpose(self) -> Self {
        Self::new(self.re.swap_dims(D - 2, D - 1), self.im.swap_dims(D - 2, D - 1))
    }

    /// Conjugate transpose over the last two dimensions.
    pub fn adjoint(self) -> Self {
        self.transpose().conj()
    }

    /// `|z|²` elementwise.
    pub fn norm_sqr(self) -> Tensor<D> {
        self.re.powi_scalar(2) + self.im.powi_scalar(2)
    }

    /// Apply the same real-tensor map to both parts.
    pub fn map<const E: usize>(self, f: impl Fn(Tensor<D>) -> Tensor<E>) -> CTensor<E> {
        CTensor { re: f(self.re), im: f(self.im) }
    }
}
