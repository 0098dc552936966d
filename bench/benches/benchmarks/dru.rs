//! DataReUploadingLinear (12544 → 10, 7 qubits, L = 10), forward and forward + backward (to ω and
//! to the input features), with the default (`eigh`: the re-upload loop on the host, `hostdru`),
//! `eigh-tensor` and Taylor primitives: `…/forward` (untracked), `…/backward` (one autodiff
//! backward through the device-tensor loop), `eigh-tensor/deferred` (its deferred adjoint,
//! `DataReUploadingLinear::forward_deferred`) and `eigh/host` (the host loop and its hand-written
//! adjoint, `hostdru::HostRun`, what training uses).
use super::{devices, full, sync, uniform};
use burn::module::Param;
use criterion::{BenchmarkId, Criterion, criterion_group};
use qcreep_backends::layers::{ConvPath, Convention, DataReUploadingLinear, Embedding, Expm, Primitives};

fn layer(device: &burn::tensor::Device, prims: Primitives) -> DataReUploadingLinear {
    DataReUploadingLinear {
        omega_re: Param::from_tensor(uniform([10, 16383], 1, device)),
        omega_im: None,
        bias_re: Param::from_tensor(uniform([10], 2, device)),
        bias_im: None,
        scale: None,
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
            let tensor = Primitives::new(Embedding::EighTensor, Expm::Eigh, ConvPath::Collapsed);
            for (name, prims) in [("eigh", Primitives::default()), ("eigh-tensor", tensor), ("taylor", Primitives::taylor())] {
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
                    g.bench_with_input(BenchmarkId::new(format!("{}/eigh/host", dev.as_str()), b), &va, |bn, v| {
                        bn.iter(|| {
                            let (psi, run, _) = qcreep_backends::hostdru::HostRun::forward(v, || (la.unitaries(), ()), 7, 10, 0.1);
                            let (vbar, ubar) = run.backward(&psi, v, |u| sync(u.re));
                            ubar + sync(vbar.into_features().expect("features given as a tensor"))
                        })
                    });
                }
                if name == "eigh-tensor" {
                    g.bench_with_input(BenchmarkId::new(format!("{}/eigh-tensor/deferred", dev.as_str()), b), &va, |bn, v| {
                        bn.iter(|| {
                            let (y, deferred) = la.forward_deferred(v.clone().detach()).expect("eigh-tensor defers its adjoint");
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
