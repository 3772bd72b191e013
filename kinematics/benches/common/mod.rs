//! What the benches share. The kinematics crate itself has no threads (it builds for wasm32);
//! the benches run the units of a study on scoped threads as the server's
//! `parallel::Threads` does (that crate depends on this one, so the benches cannot call it).

use std::sync::atomic::{AtomicUsize, Ordering};

use kinematics::runner::Runner;

/// Units on `.0` scoped threads, taken from a shared counter.
pub struct Scoped(pub usize);

impl Runner for Scoped {
    fn run(&self, n: usize, unit: &(dyn Fn(usize) + Sync)) {
        let next = AtomicUsize::new(0);
        std::thread::scope(|s| {
            for _ in 0..self.0.max(1) {
                s.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    unit(i);
                });
            }
        });
    }
}
