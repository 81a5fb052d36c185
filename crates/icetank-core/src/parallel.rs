//! Parallel loops behind the `parallel` feature.
//!
//! Only two loop shapes are used in the engine: per-item loops that write slot `i` alone, and
//! reductions over fixed-size chunks summed in chunk order. Both give bit-identical results for
//! any thread count.

/// Mutable iterator over a slice: rayon's `par_iter_mut` with the `parallel` feature, the
/// standard one without. The rest of the chain (`zip`, `enumerate`, `for_each`) reads the same.
#[macro_export]
macro_rules! par_iter_mut {
    ($v:expr) => {{
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            $v.par_iter_mut().with_min_len(256)
        }
        #[cfg(not(feature = "parallel"))]
        {
            $v.iter_mut()
        }
    }};
}

/// Mutable iterator over fixed-size chunks of a slice, as [`par_iter_mut!`]: the chunking, and
/// so the order of any per-chunk sums, is the same for any thread count.
#[macro_export]
macro_rules! par_chunks_mut {
    ($v:expr, $n:expr) => {{
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            $v.par_chunks_mut($n)
        }
        #[cfg(not(feature = "parallel"))]
        {
            $v.chunks_mut($n)
        }
    }};
}

/// Shared iterator over a slice, as [`par_iter_mut!`].
#[macro_export]
macro_rules! par_iter {
    ($v:expr) => {{
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            $v.par_iter().with_min_len(256)
        }
        #[cfg(not(feature = "parallel"))]
        {
            $v.iter()
        }
    }};
}

/// Chunk length of deterministic reductions: fixed, so the summation order never depends on
/// the number of threads.
pub const REDUCE_CHUNK: usize = 1024;

/// Sums `f(i)` over `0..n` in a fixed order: chunk sums in parallel, then the chunk sums in
/// chunk order.
pub fn sum_indexed<T, F>(n: usize, zero: T, f: F) -> T
where
    T: Copy + Send + Sync + std::ops::Add<Output = T>,
    F: Fn(usize) -> T + Sync + Send,
{
    let chunks = n.div_ceil(REDUCE_CHUNK);
    let chunk_sum = |c: usize| {
        let mut s = zero;
        for i in c * REDUCE_CHUNK..((c + 1) * REDUCE_CHUNK).min(n) {
            s = s + f(i);
        }
        s
    };
    #[cfg(feature = "parallel")]
    let partial: Vec<T> = {
        use rayon::prelude::*;
        (0..chunks).into_par_iter().map(chunk_sum).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let partial: Vec<T> = (0..chunks).map(chunk_sum).collect();
    partial.into_iter().fold(zero, |a, b| a + b)
}

/// Maximum of `f(i)` over `0..n` (order-independent for finite values; NaN propagates as
/// infinity so guards see it).
pub fn max_indexed<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync + Send,
{
    let g = |i: usize| {
        let v = f(i);
        if v.is_nan() { f64::INFINITY } else { v }
    };
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        (0..n).into_par_iter().with_min_len(1024).map(g).reduce(|| f64::NEG_INFINITY, f64::max)
    }
    #[cfg(not(feature = "parallel"))]
    {
        (0..n).map(g).fold(f64::NEG_INFINITY, f64::max)
    }
}

/// A permutation applied in place, cycle by cycle: new slot k takes the item of old slot
/// `order[k]`. Reordering large stores this way needs one flag per slot instead of a second
/// copy of every array.
pub struct Permutation {
    order: Vec<u32>,
}

impl Permutation {
    pub fn new(order: Vec<u32>) -> Self {
        Permutation { order }
    }

    pub fn apply<T>(&self, v: &mut [T]) {
        debug_assert_eq!(v.len(), self.order.len());
        self.apply_by_swaps(|a, b| v.swap(a, b));
    }

    /// The same on any store that can swap two of its slots.
    pub fn apply_by_swaps(&self, mut swap: impl FnMut(usize, usize)) {
        let n = self.order.len();
        let mut done = vec![false; n];
        for start in 0..n {
            if done[start] {
                continue;
            }
            // Walk the cycle: slot k receives old order[k].
            let mut k = start;
            loop {
                done[k] = true;
                let from = self.order[k] as usize;
                if from == start {
                    break;
                }
                swap(k, from);
                k = from;
            }
        }
    }

    pub fn into_order(self) -> Vec<u32> {
        self.order
    }
}
