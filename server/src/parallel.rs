//! The kinematics crate's [`Runner`] on threads (the crate itself has none, so it builds for
//! wasm32): scoped threads, one per core by default, with a job's cancel flag and the command
//! line's progress bar.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use kinematics::runner::Runner;

/// Told after each unit of work of a batch: (units done, units in the batch).
pub type OnDone = Arc<dyn Fn(usize, usize) + Send + Sync>;

/// Runs independent candidate fits on `threads` scoped threads; with a cancel flag, the
/// diagnosis stops at its next candidate once the flag is set; with `progress`, each unit
/// done is told (the command line's progress bar).
pub struct Threads {
    pub threads: usize,
    pub cancel: Option<Arc<AtomicBool>>,
    pub progress: Option<OnDone>,
}

impl Default for Threads {
    fn default() -> Self {
        Threads::new(
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
        )
    }
}

impl Threads {
    pub fn new(threads: usize) -> Self {
        Threads {
            threads,
            cancel: None,
            progress: None,
        }
    }

    /// The same threads, telling `on_done` after each unit of work.
    pub fn with_progress(mut self, on_done: OnDone) -> Self {
        self.progress = Some(on_done);
        self
    }

    /// The same threads, stopping when `flag` is set (a job's cancel request).
    pub fn with_cancel(mut self, flag: Arc<AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }
}

/// The diagnosis' candidate fits, the Monte Carlo trials and the stiffness studies' poses.
impl Runner for Threads {
    fn run(&self, n: usize, unit: &(dyn Fn(usize) + Sync)) {
        let Some(tell) = &self.progress else {
            run_units(self.threads, n, unit);
            return;
        };
        let done = AtomicUsize::new(0);
        run_units(self.threads, n, &|i| {
            unit(i);
            tell(done.fetch_add(1, Ordering::Relaxed) + 1, n);
        });
    }

    fn cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::SeqCst))
    }
}

/// `unit(0) .. unit(n - 1)` on up to `threads` scoped threads. A worker that panics loses
/// the unit it was in (and, if every worker panics, the units left).
fn run_units(threads: usize, n: usize, unit: &(dyn Fn(usize) + Sync)) {
    let threads = threads.clamp(1, n.max(1));
    if threads == 1 {
        (0..n).for_each(unit);
        return;
    }
    // Work stealing by a shared counter: the units differ a lot in cost.
    let next = AtomicUsize::new(0);
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    unit(i);
                })
            })
            .collect();
        for h in handles {
            // A worker that panicked is gone; the others went on taking units.
            let _ = h.join();
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// Every unit of a batch is told once, on any number of threads, and the last count told
    /// is the batch's length: what the command line's bar shows.
    #[test]
    fn progress_counts_every_unit_once() {
        for threads in [1, 3] {
            let told = Arc::new(Mutex::new(Vec::new()));
            let t = told.clone();
            let runner = Threads::new(threads).with_progress(Arc::new(move |done, n| {
                t.lock().unwrap().push((done, n));
            }));
            let out = kinematics::runner::map(&runner, 17, &|i| i * 2);
            assert_eq!(out, (0..17).map(|i| Some(i * 2)).collect::<Vec<_>>());
            let mut seen = told.lock().unwrap().clone();
            seen.sort();
            assert_eq!(seen, (1..=17).map(|d| (d, 17)).collect::<Vec<_>>());
        }
    }
}
