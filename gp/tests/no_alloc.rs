//! Repeated queries and online window updates do not allocate once the workspace and
//! the window are sized. A counting global allocator checks it.
#![allow(unsafe_code)] // the counting allocator below; test binary only
#![allow(clippy::unwrap_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use dmpc_gp::{
    BatchDerivatives, Dataset, GaussianProcess, InputPeriod, Kernel, OnlineGp, PriorMean,
    latin_hypercube,
};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<F: FnMut()>(mut f: F) -> usize {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    f();
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

fn make_gp(kernel: Kernel, prior: PriorMean, n: usize) -> GaussianProcess {
    let x = latin_hypercube(n, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 2.0], 1).unwrap();
    let y = x
        .chunks_exact(3)
        .map(|a| (3.0 * a[0] + a[2]).sin())
        .collect();
    GaussianProcess::builder(kernel, Dataset::from_flat(3, x, y).unwrap())
        .noise_variance(1e-3)
        .prior_mean(prior)
        .input_period(Some(InputPeriod {
            dim: 2,
            period: 2.0,
        }))
        .build()
        .unwrap()
}

#[test]
fn queries_and_window_updates_do_not_allocate() {
    // One test function: the counter is global, and tests run in parallel threads.
    for kernel in [
        Kernel::se_ard(0.5, &[0.3, 0.4, 0.5]),
        Kernel::periodic_se(0.5, 1.0, 2.0, 2, &[0.3, 0.4], &[0, 1]),
        Kernel::matern32_ard(0.5, &[0.3, 0.4, 0.5]) + Kernel::Constant { value: 0.1 },
    ] {
        let gp = make_gp(kernel.clone(), PriorMean::DataMean, 50);
        let mut ws = gp.workspace(&[0, 1]).unwrap();
        let pts = latin_hypercube(20, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 6.0], 2).unwrap();
        let mut mu = vec![0.0; 20];
        let mut var = vec![0.0; 20];
        let mut buf = vec![0.0; 20 * 4 * 4];
        let mut acc = 0.0;
        let n = count(|| {
            for a in pts.chunks_exact(3) {
                acc += gp.mean(a, &mut ws).unwrap();
                acc += gp.mean_and_variance(a, &mut ws).unwrap().1;
                acc += gp.mean_derivatives(a, &mut ws).unwrap().hessian[3];
                acc += gp
                    .posterior_derivatives(a, &mut ws)
                    .unwrap()
                    .variance
                    .hessian[1];
            }
            gp.predict_batch(&pts, &mut mu, Some(&mut var), &mut ws)
                .unwrap();
            let (mg, rest) = buf.split_at_mut(40);
            let (mh, rest) = rest.split_at_mut(80);
            let (vg, vh) = rest.split_at_mut(40);
            gp.posterior_derivatives_batch(
                &pts,
                &mut ws,
                BatchDerivatives {
                    mean: &mut mu,
                    mean_gradient: mg,
                    mean_hessian: mh,
                    variance: &mut var,
                    variance_gradient: vg,
                    variance_hessian: &mut vh[..80],
                },
            )
            .unwrap();
        });
        assert!(acc.is_finite());
        assert_eq!(n, 0, "{kernel:?}: queries allocated {n} times");

        for prior in [PriorMean::DataMean, PriorMean::FittedConstant] {
            let mut online = OnlineGp::new(make_gp(kernel.clone(), prior, 60), 60).unwrap();
            let stream = latin_hypercube(100, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 2.0], 3).unwrap();
            let n = count(|| {
                for x in stream.chunks_exact(3) {
                    online.push(x, x[0] * x[2]).unwrap();
                }
            });
            assert_eq!(online.refactorisations(), 0);
            assert_eq!(
                n, 0,
                "{kernel:?} {prior:?}: window updates allocated {n} times"
            );
        }
    }
}
