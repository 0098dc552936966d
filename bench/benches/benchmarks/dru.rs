//! DataReUploadingLinear (12544 → 10, 7 qubits, L = 10), forward and forward + backward (to ω and
//! to the input features), with the default (eigh) and the Taylor primitives; for eigh also the
//! deferred adjoint that training uses (`eigh/deferred`: the head's backward, then `∂L/∂v` from
//! the recorded cotangents, `DataReUploadingLinear::forward_deferred`).
use super::{devices, full, sync, uniform};
use burn::module::Param;
use criterion::{BenchmarkId, Criterion, criterion_group};
use qcreep_backends::layers::{Convention, DataReUploadingLinear, Primitives};

fn layer(device: &burn::tensor::Device, prims: Primitives) -> DataReUploadingLinear {
    DataReUploadingLinear {
        omega_re: Param::from_tensor(uniform([10, 16383], 1, device)),
        omega_im: None,
        bias_re: Param::from_tensor(uniform([10], 2, device)),
        bias_im: None,
        qubits: 7,
        convention: Convention::Code,
        prims,
    }
}

fn dru(c: &mut Criterion) {
    let mut g = c.benchmark_group("dru");
    g.sample_size(10);
    let batches: Vec<usize> = if full() { vec![8, 200] } else { vec![1] };
    for (dev, device) in devices("dru") {
        for &b in &batches {
            for (name, prims) in [("eigh", Primitives::default()), ("taylor", Primitives::taylor())] {
                if name == "taylor" && b > 8 {
                    continue;
                }
                let v = uniform([b, 12544], 3, &device);
                let l = layer(&device, prims.clone());
                g.bench_with_input(BenchmarkId::new(format!("{}/{name}/forward", dev.as_str()), b), &v, |bn, v| bn.iter(|| sync(l.forward(v.clone()))));
                let ad = device.clone().autodiff();
                let la = layer(&ad, prims);
                let va = uniform([b, 12544], 3, &ad).require_grad();
                g.bench_with_input(BenchmarkId::new(format!("{}/{name}/backward", dev.as_str()), b), &va, |bn, v| {
                    bn.iter(|| {
                        let grads = la.forward(v.clone()).sum().backward();
                        sync(la.omega_re.grad(&grads).expect("ω has a gradient"));
                        sync(v.grad(&grads).expect("the input has a gradient"))
                    })
                });
                if name == "eigh" {
                    g.bench_with_input(BenchmarkId::new(format!("{}/eigh/deferred", dev.as_str()), b), &va, |bn, v| {
                        bn.iter(|| {
                            let (y, deferred) = la.forward_deferred(v.clone().detach()).expect("eigh defers its adjoint");
                            let grads = y.sum().backward();
                            sync(la.omega_re.grad(&grads).expect("ω has a gradient"));
                            sync(DataReUploadingLinear::hamiltonian_cotangent(deferred.adjoint(&grads), 12544))
                        })
                    });
                }
            }
        }
    }
    g.finish();
}

criterion_group!(group, dru);
