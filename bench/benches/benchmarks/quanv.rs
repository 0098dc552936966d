//! FlippedQuanv3x3 (32 → 16 channels on 30×30 inputs, the second layer of HybridNet), forward and
//! forward + backward, fast (GEMM and Burn conv2d) and literal paths.
use super::{devices, full, sync, uniform};
use burn::module::Param;
use criterion::{BenchmarkId, Criterion, criterion_group};
use qcreep_backends::layers::{ConvPath, FlippedQuanv3x3, Primitives, QuanvPath};

fn layer(device: &burn::tensor::Device, path: QuanvPath, conv: ConvPath) -> FlippedQuanv3x3 {
    FlippedQuanv3x3 {
        theta_re: Param::from_tensor(uniform([16, 32, 15], 1, device)),
        theta_im: None,
        bias_re: Param::from_tensor(uniform([16, 1], 2, device)),
        bias_im: None,
        prims: Primitives { quanv: path, conv, ..Primitives::default() },
    }
}

fn quanv(c: &mut Criterion) {
    let mut g = c.benchmark_group("quanv");
    g.sample_size(10);
    let batches: Vec<usize> = if full() { vec![8, 200] } else { vec![1] };
    for (dev, device) in devices("quanv") {
        for &b in &batches {
            for (name, path, conv) in [("gemm", QuanvPath::Fast, ConvPath::Gemm), ("conv2d", QuanvPath::Fast, ConvPath::Burn), ("literal", QuanvPath::Literal, ConvPath::Gemm)] {
                if path == QuanvPath::Literal && b > 8 {
                    continue;
                }
                let x = uniform([b, 32, 30, 30], 3, &device);
                let l = layer(&device, path, conv);
                g.bench_with_input(BenchmarkId::new(format!("{}/{name}/forward", dev.as_str()), b), &x, |bn, x| bn.iter(|| sync(l.forward(x.clone()))));
                let ad = device.clone().autodiff();
                let la = layer(&ad, path, conv);
                let xa = uniform([b, 32, 30, 30], 3, &ad).require_grad();
                g.bench_with_input(BenchmarkId::new(format!("{}/{name}/backward", dev.as_str()), b), &xa, |bn, x| {
                    bn.iter(|| {
                        let grads = la.forward(x.clone()).sum().backward();
                        sync(la.theta_re.grad(&grads).expect("θ has a gradient"))
                    })
                });
            }
        }
    }
    g.finish();
}

criterion_group!(group, quanv);
