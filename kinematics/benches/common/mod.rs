//! What the benches share. The kinematics crate itself has no threads (it builds for wasm32);
//! the benches map poses and trials on scoped threads as the server's `parallel::run_indexed`
//! does (that crate depends on this one, so the benches cannot call it).

use std::sync::atomic::{AtomicUsize, Ordering};

/// `f(0) .. f(n - 1)` on `threads` scoped threads, taken from a shared counter, results in
/// index order.
pub fn map_indexed<T: Send>(threads: usize, n: usize, f: &(dyn Fn(usize) -> T + Sync)) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let parts: Vec<Vec<(usize, T)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads.max(1))
            .map(|_| {
                s.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            break;
                        }
                        out.push((i, f(i)));
                    }
                    out
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("worker"))
            .collect()
    });
    let mut all: Vec<(usize, T)> = parts.into_iter().flatten().collect();
    all.sort_by_key(|(i, _)| *i);
    all.into_iter().map(|(_, t)| t).collect()
}
