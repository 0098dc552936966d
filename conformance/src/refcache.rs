//! The float64 reference's whole-model results, memoised by their inputs for one gate run.
//!
//! A whole-model check draws its parameters and images from the seed and the check's salt, never
//! from the device, so every device of a run compares against the same reference result; and the
//! checks that differ only in the Burn side's primitives (`grad.level2`, `.layered`,
//! `.single_pass`, `.taylor`, `.eigh_tensor`, `.complex.eigh_faer`) share a salt, so their
//! reference inputs are the same too. Computing the reference once per distinct input instead of
//! once per check and device matters: on flex it was about two thirds of the gate's CPU time
//! (`perf record` of `qcreep conform --device flex --dtype f64`: `matrixmultiply`'s complex GEMM
//! 51%, the reference's linear solves and layers ~13%).
//!
//! The key is the inputs themselves: the level, the convention, every parameter's name, shape and
//! f64 bits, the images' shape and bits and the labels, hashed by two unrelated 64-bit hashes
//! (SipHash and FNV-1a) into 128 bits, so two different inputs never share a result. A result that
//! failed is not kept: the next check with those inputs computes it again and reports its own error.
//! [`clear`] empties the cache; [`crate::gate::run`] calls it when it ends, so each run computes
//! its own reference.
use ndarray::{Array2, Array4};
use qcreep_reference::model::{HybridNet, Params};
use std::any::Any;
use std::collections::HashMap;
use std::hash::Hasher;
use std::sync::{Arc, LazyLock, Mutex, PoisonError};

type Slot = Arc<Mutex<Option<Arc<dyn Any + Send + Sync>>>>;

static CACHE: LazyLock<Mutex<HashMap<(u128, &'static str), Slot>>> = LazyLock::new(|| Mutex::new(HashMap::new()));

/// Two unrelated 64-bit hashes fed the same words.
struct Key {
    sip: std::collections::hash_map::DefaultHasher,
    fnv: u64,
}

impl Key {
    fn new() -> Self {
        Key { sip: std::collections::hash_map::DefaultHasher::new(), fnv: 0xcbf2_9ce4_8422_2325 }
    }
    fn word(&mut self, w: u64) {
        self.sip.write_u64(w);
        for b in w.to_le_bytes() {
            self.fnv = (self.fnv ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn bytes(&mut self, s: &[u8]) {
        self.word(s.len() as u64);
        for c in s.chunks(8) {
            let mut w = [0u8; 8];
            w[..c.len()].copy_from_slice(c);
            self.word(u64::from_le_bytes(w));
        }
    }
    fn floats<'a>(&mut self, shape: &[usize], values: impl Iterator<Item = &'a f64>) {
        self.word(shape.len() as u64);
        for &d in shape {
            self.word(d as u64);
        }
        for v in values {
            self.word(v.to_bits());
        }
    }
    fn finish(self) -> u128 {
        ((self.sip.finish() as u128) << 64) | self.fnv as u128
    }
}

fn key(net: &HybridNet, x: &Array4<f64>, labels: Option<&[usize]>) -> u128 {
    let mut k = Key::new();
    k.word(net.level as u64);
    k.bytes(format!("{:?}", net.convention).as_bytes());
    k.word(net.params.len() as u64);
    for (name, p) in &net.params {
        k.bytes(name.as_bytes());
        k.floats(p.re.shape(), p.re.iter());
        match &p.im {
            Some(im) => {
                k.word(1);
                k.floats(im.shape(), im.iter());
            }
            None => k.word(0),
        }
    }
    k.floats(x.shape(), x.iter());
    if let Some(l) = labels {
        k.word(l.len() as u64);
        for &y in l {
            k.word(y as u64);
        }
    }
    k.finish()
}

/// `f()` for `key`, computed once: a second caller with the same key waits for the first and
/// shares its result; an error is returned and not kept.
fn memo<T: Send + Sync + 'static, E>(what: &'static str, key: u128, f: impl FnOnce() -> Result<T, E>) -> Result<Arc<T>, E> {
    let slot: Slot = CACHE.lock().unwrap_or_else(PoisonError::into_inner).entry((key, what)).or_default().clone();
    // A check that panicked while computing poisoned only its own slot, which still holds `None`.
    let mut held = slot.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(v) = held.as_ref().and_then(|v| v.clone().downcast::<T>().ok()) {
        return Ok(v);
    }
    let v = Arc::new(f()?);
    *held = Some(v.clone());
    Ok(v)
}

/// The reference's gradients of the mean cross-entropy ([`HybridNet::loss_and_grads`]).
pub(crate) fn grads(net: &HybridNet, x: &Array4<f64>, labels: &[usize]) -> qcreep_reference::Result<Arc<Params>> {
    memo("grads", key(net, x, Some(labels)), || net.loss_and_grads(x, labels).map(|(_, _, g)| g))
}

/// The reference's logits ([`HybridNet::forward`]).
pub(crate) fn logits(net: &HybridNet, x: &Array4<f64>) -> qcreep_reference::Result<Arc<Array2<f64>>> {
    memo("logits", key(net, x, None), || net.forward(x).map(|f| f.logits))
}

/// Forget every result.
pub(crate) fn clear() {
    CACHE.lock().unwrap_or_else(PoisonError::into_inner).clear();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_computation_per_input_and_none_kept_for_an_error() {
        let calls = std::sync::atomic::AtomicUsize::new(0);
        let f = || {
            calls.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            Ok::<_, ()>(7u32)
        };
        // A key no real input hashes to in this test's lifetime: the high bits of a SipHash.
        let k = 0xdead_beef_u128 << 64;
        assert_eq!(*memo("test", k, f).unwrap(), 7);
        assert_eq!(*memo("test", k, f).unwrap(), 7);
        assert_eq!(calls.load(std::sync::atomic::Ordering::SeqCst), 1, "the second call is served from the cache");
        assert!(memo::<u32, _>("test", k + 1, || Err("no")).is_err());
        assert_eq!(*memo("test", k + 1, f).unwrap(), 7, "an error is not kept");
        assert_eq!(calls.load(std::sync::atomic::Ordering::SeqCst), 2);
    }

    #[test]
    fn the_key_sees_every_input() {
        let mut params = Params::new();
        params.insert("w".into(), qcreep_reference::model::Param { re: ndarray::ArrayD::zeros(vec![2, 2]), im: None });
        let net = HybridNet { level: 2, convention: qcreep_reference::Convention::Code, params };
        let x = Array4::<f64>::zeros((1, 1, 2, 2));
        let base = key(&net, &x, Some(&[3]));
        let with = |level: u8, convention, params: Params| key(&HybridNet { level, convention, params }, &x, Some(&[3]));
        let code = qcreep_reference::Convention::Code;
        assert_ne!(with(1, code, net.params.clone()), base, "level");
        assert_ne!(with(2, qcreep_reference::Convention::Paper, net.params.clone()), base, "convention");
        let mut p = net.params.clone();
        p.get_mut("w").unwrap().re[[1, 1]] = -0.0;
        assert_ne!(with(2, code, p), base, "a parameter's bits (-0.0 against 0.0)");
        let mut p = net.params.clone();
        p.get_mut("w").unwrap().im = Some(ndarray::ArrayD::zeros(vec![2, 2]));
        assert_ne!(with(2, code, p), base, "an imaginary part");
        let mut p = net.params.clone();
        let w = p.remove("w").unwrap();
        p.insert("v".into(), w);
        assert_ne!(with(2, code, p), base, "a parameter's name");
        let mut x2 = x.clone();
        x2[[0, 0, 1, 0]] = 1e-300;
        assert_ne!(key(&net, &x2, Some(&[3])), base, "an image");
        assert_ne!(key(&net, &x, Some(&[4])), base, "a label");
        assert_ne!(key(&net, &x.clone().into_shape_with_order((1, 1, 4, 1)).unwrap(), Some(&[3])), base, "the images' shape");
        assert_eq!(with(2, code, net.params.clone()), base, "equal inputs, equal keys");
    }
}
