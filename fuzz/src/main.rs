//! `paracal-fuzz`: a fuzzing harness for every reader of user input (issue 18), on stable
//! Rust, so it runs wherever the tests run (no nightly, no libFuzzer).
//!
//! ```text
//! cargo run -p paracal-fuzz --release -- list
//! cargo run -p paracal-fuzz --release -- run all --seconds 600        # the long runs
//! cargo run -p paracal-fuzz -- run campaign_csv --seconds 5            # scripts/test-all
//! ```
//!
//! How it works, per target ([`targets::TARGETS`]):
//! - The corpus starts from `fuzz/corpus/<target>/` (valid files and edge cases).
//! - Each round takes a corpus entry and applies 1-8 mutations, their choice and place drawn
//!   by [`arbitrary::Unstructured`] from seeded random bytes: bit flips, special bytes,
//!   deleted, repeated or swapped ranges and lines, dictionary words (column and field
//!   names), numbers replaced by extremes (NaN, 1e308, 2^64, -0), splices of two entries,
//!   and for JSON targets a random node of the parsed tree replaced or nested.
//! - The target runs under `catch_unwind`. An input whose outcome (ok, or its error's class)
//!   was not seen before joins the corpus (`--save` writes the new ones to `fuzz/corpus/`).
//! - A panic saves the input to `fuzz/artifacts/<target>/crash-<hash>` and fails the run. A
//!   watchdog thread saves and fails an input that runs longer than `--timeout-s` (a hang),
//!   and one whose live heap passes `--memory-mb` (the global allocator counts every byte).
//!
//! Without coverage feedback this finds less than libFuzzer would in the same time; the
//! outcome classes and the structure-aware JSON mutations make up part of it.

mod targets;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::HashSet;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use arbitrary::Unstructured;
use rand::rngs::StdRng;
use rand::{RngCore, SeedableRng};
use serde_json::Value;

use targets::{Target, TARGETS};

// ---- The heap bound: a counting allocator -------------------------------------------------

/// Bytes currently allocated, and the most ever.
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// The most allocated since the current input started (reset before each input).
static INPUT_PEAK: AtomicUsize = AtomicUsize::new(0);
static LIMIT: AtomicUsize = AtomicUsize::new(usize::MAX);
/// Set when an allocation passed the limit: the watchdog saves the input and exits.
static OVER: AtomicBool = AtomicBool::new(false);

thread_local! {
    /// The watchdog's own allocations are never held back.
    static EXEMPT: Cell<bool> = const { Cell::new(false) };
}

struct Counting;

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        hold_if_over(layout.size());
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
            INPUT_PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        hold_if_over(new_size.saturating_sub(layout.size()));
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
            let live = LIVE.fetch_add(new_size, Ordering::Relaxed) + new_size;
            PEAK.fetch_max(live, Ordering::Relaxed);
            INPUT_PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }
}

/// An allocation that would pass the limit never returns: the thread sleeps until the
/// watchdog has saved the input and ended the process (returning null would abort before
/// anything is saved).
fn hold_if_over(extra: usize) {
    if EXEMPT.with(Cell::get) {
        return;
    }
    if LIVE.load(Ordering::Relaxed).saturating_add(extra) > LIMIT.load(Ordering::Relaxed) {
        OVER.store(true, Ordering::SeqCst);
        loop {
            std::thread::sleep(Duration::from_secs(1));
        }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

// ---- Mutations ----------------------------------------------------------------------------

const SPECIAL_BYTES: &[u8] = b"\0\xff\n\r,;\"' -.e09{}[]:\t#";
const NUMBERS: &[&str] = &[
    "NaN",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "0",
    "-0",
    "1e999",
    "18446744073709551616",
    "-9223372036854775809",
    "4294967296",
    "999999999",
    "0.000",
    "-1",
    "3.4e38",
    "1.0000000000000002",
    "1_000",
    "0x10",
    "+5",
    ".5",
    "5.",
    "1e",
    "--1",
];
const GENERAL: &[&str] = &[
    ",", ",,", "\n", "\r\n", "\n\n", "\"", "\"\"", "\u{feff}", "null", "true", "[]", "{}",
    "[[[[[[[[", "{\"a\":", "é", "\u{202e}", "\t", " ",
];

fn is_number_byte(b: u8) -> bool {
    b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'+' | b'e' | b'E')
}

/// Byte ranges of the numbers in `data` (runs of digits, signs, points, exponents).
fn number_spans(data: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < data.len() {
        if data[i].is_ascii_digit() {
            let mut a = i;
            while a > 0 && is_number_byte(data[a - 1]) {
                a -= 1;
            }
            let mut b = i;
            while b < data.len() && is_number_byte(data[b]) {
                b += 1;
            }
            out.push((a, b));
            i = b;
        } else {
            i += 1;
        }
    }
    out
}

fn line_spans(data: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &b) in data.iter().enumerate() {
        if b == b'\n' {
            out.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < data.len() {
        out.push((start, data.len()));
    }
    out
}

fn pick<'a, T>(u: &mut Unstructured<'_>, items: &'a [T]) -> Option<&'a T> {
    if items.is_empty() {
        return None;
    }
    items.get(u.choose_index(items.len()).ok()?)
}

fn index(u: &mut Unstructured<'_>, len: usize) -> usize {
    if len == 0 {
        return 0;
    }
    u.choose_index(len).unwrap_or(0)
}

/// One mutation of `data`, chosen by `u`; `other` is another corpus entry for splices.
fn mutate_once(u: &mut Unstructured<'_>, data: &mut Vec<u8>, other: &[u8], target: &Target) {
    let op: u8 = u.int_in_range(0..=12).unwrap_or(0);
    match op {
        0 if !data.is_empty() => {
            let i = index(u, data.len());
            let bit: u8 = u.int_in_range(0..=7).unwrap_or(0);
            data[i] ^= 1 << bit;
        }
        1 if !data.is_empty() => {
            let i = index(u, data.len());
            data[i] = *pick(u, SPECIAL_BYTES).unwrap_or(&b',');
        }
        2 if !data.is_empty() => {
            let a = index(u, data.len());
            let n = 1 + index(u, 64.min(data.len() - a));
            data.drain(a..(a + n).min(data.len()));
        }
        3 if !data.is_empty() => {
            // Repeat a range in place: long fields, many columns.
            let a = index(u, data.len());
            let n = 1 + index(u, 32.min(data.len() - a));
            let piece = data[a..(a + n).min(data.len())].to_vec();
            let times = (1 + index(u, 40)).min(MAX_INPUT / piece.len().max(1));
            for _ in 0..times {
                data.splice(a..a, piece.iter().copied());
            }
        }
        4 => {
            let word = match u.int_in_range(0..=2).unwrap_or(0) {
                0 => pick(u, target.dictionary).copied().unwrap_or(","),
                1 => pick(u, NUMBERS).copied().unwrap_or("0"),
                _ => pick(u, GENERAL).copied().unwrap_or(","),
            };
            let at = index(u, data.len() + 1);
            data.splice(at..at, word.bytes());
        }
        5 => {
            // A number replaced by an extreme one: the readers' range and finiteness checks.
            let spans = number_spans(data);
            if let Some(&(a, b)) = pick(u, &spans) {
                let n = pick(u, NUMBERS).copied().unwrap_or("NaN");
                data.splice(a..b, n.bytes());
            }
        }
        6 if !other.is_empty() => {
            let cut = index(u, data.len() + 1);
            let from = index(u, other.len());
            data.truncate(cut);
            data.extend_from_slice(&other[from..]);
        }
        7 => {
            let lines = line_spans(data);
            if let Some(&(a, b)) = pick(u, &lines) {
                let line = data[a..b].to_vec();
                // Bounded so that an input never grows far past MAX_INPUT before it is cut.
                let times = (1 + index(u, 60)).min(MAX_INPUT / line.len().max(1));
                for _ in 0..times {
                    data.splice(b..b, line.iter().copied());
                }
            }
        }
        8 => {
            let lines = line_spans(data);
            if let Some(&(a, b)) = pick(u, &lines) {
                data.drain(a..b);
            }
        }
        9 => {
            let lines = line_spans(data);
            if lines.len() >= 2 {
                let i = index(u, lines.len());
                let j = index(u, lines.len());
                let (i, j) = (i.min(j), i.max(j));
                if i != j {
                    let (a, b) = lines[i];
                    let (c, d) = lines[j];
                    let mut out = data[..a].to_vec();
                    out.extend_from_slice(&data[c..d]);
                    out.extend_from_slice(&data[b..c]);
                    out.extend_from_slice(&data[a..b]);
                    out.extend_from_slice(&data[d..]);
                    *data = out;
                }
            }
        }
        10 => {
            let at = index(u, data.len() + 1);
            data.truncate(at);
        }
        11 if target.json => mutate_json(u, data),
        12 => {
            // A field swapped with its neighbour: columns out of order.
            let spans: Vec<usize> = data
                .iter()
                .enumerate()
                .filter(|(_, b)| **b == b',')
                .map(|(i, _)| i)
                .collect();
            if let Some(&c) = pick(u, &spans) {
                let a = data[..c]
                    .iter()
                    .rposition(|b| *b == b',' || *b == b'\n')
                    .map_or(0, |p| p + 1);
                let b = data[c + 1..]
                    .iter()
                    .position(|b| *b == b',' || *b == b'\n')
                    .map_or(data.len(), |p| c + 1 + p);
                let left = data[a..c].to_vec();
                let right = data[c + 1..b].to_vec();
                let mut out = data[..a].to_vec();
                out.extend_from_slice(&right);
                out.push(b',');
                out.extend_from_slice(&left);
                out.extend_from_slice(&data[b..]);
                *data = out;
            }
        }
        _ => {
            let at = index(u, data.len() + 1);
            let b = *pick(u, SPECIAL_BYTES).unwrap_or(&b'\n');
            data.insert(at, b);
        }
    }
}

/// Replaces a random node of a JSON document (or nests it, or drops it) and writes it back.
fn mutate_json(u: &mut Unstructured<'_>, data: &mut Vec<u8>) {
    let Ok(mut v) = serde_json::from_slice::<Value>(data) else {
        return;
    };
    let mut count = 0usize;
    count_nodes(&v, &mut count);
    let target = index(u, count.max(1));
    let mut seen = 0usize;
    let replacement = random_value(u, 0);
    replace_node(&mut v, target, &mut seen, replacement);
    if let Ok(text) = serde_json::to_vec(&v) {
        *data = text;
    }
}

fn count_nodes(v: &Value, n: &mut usize) {
    *n += 1;
    match v {
        Value::Array(a) => a.iter().for_each(|x| count_nodes(x, n)),
        Value::Object(m) => m.values().for_each(|x| count_nodes(x, n)),
        _ => {}
    }
}

fn replace_node(v: &mut Value, target: usize, seen: &mut usize, with: Value) -> bool {
    if *seen == target {
        *v = match with {
            // Sometimes the old value nested one level deeper, sometimes repeated.
            Value::String(s) if s == "nest" => Value::Array(vec![v.take()]),
            Value::String(s) if s == "repeat" => Value::Array(vec![v.clone(); 50]),
            other => other,
        };
        return true;
    }
    *seen += 1;
    match v {
        Value::Array(a) => {
            for x in a.iter_mut() {
                if replace_node(x, target, seen, with.clone()) {
                    return true;
                }
            }
        }
        Value::Object(m) => {
            for x in m.values_mut() {
                if replace_node(x, target, seen, with.clone()) {
                    return true;
                }
            }
        }
        _ => {}
    }
    false
}

fn random_value(u: &mut Unstructured<'_>, depth: usize) -> Value {
    let pick_of: u8 = u.int_in_range(0..=9).unwrap_or(0);
    match pick_of {
        0 => Value::Null,
        1 => Value::Bool(u.arbitrary().unwrap_or(false)),
        2 => serde_json::json!(u.arbitrary::<i64>().unwrap_or(0)),
        3 => {
            let x: f64 = u.arbitrary().unwrap_or(0.0);
            serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
        }
        4 => serde_json::json!(
            *pick(u, &[0.0, -0.0, 1e308, -1e308, 1e-320, 1e6, -1.0]).unwrap_or(&0.0)
        ),
        5 => Value::String(u.arbitrary::<String>().unwrap_or_default()),
        6 => Value::String("nest".into()),
        7 => Value::String("repeat".into()),
        8 if depth < 3 => Value::Array(
            (0..index(u, 4))
                .map(|_| random_value(u, depth + 1))
                .collect(),
        ),
        _ => Value::String(
            pick(
                u,
                &["mm", "deg", "hybrid", "serial", "ur5", "", "x", "identify"],
            )
            .copied()
            .unwrap_or("")
            .into(),
        ),
    }
}

// ---- The engine ---------------------------------------------------------------------------

struct Options {
    seconds: f64,
    seed: u64,
    timeout: Duration,
    memory_bytes: usize,
    save: bool,
    /// `<dir>/<target>/` holds each target's corpus.
    corpus: PathBuf,
    /// `<dir>/<target>/` gets the crashes, timeouts and heap overruns.
    artifacts: PathBuf,
}

/// What the watchdog watches: the input running now and since when.
struct Running {
    target: Mutex<&'static str>,
    input: Mutex<Vec<u8>>,
    /// Milliseconds since `epoch` when the current input started; 0 when idle.
    since_ms: AtomicU64,
    epoch: Instant,
}

fn hash_of(data: &[u8]) -> String {
    let mut h = DefaultHasher::new();
    data.hash(&mut h);
    format!("{:016x}", h.finish())
}

fn save_artifact(artifacts: &Path, target: &str, what: &str, data: &[u8]) -> PathBuf {
    let dir = artifacts.join(target);
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("{what}-{}", hash_of(data)));
    let _ = std::fs::write(&path, data);
    path
}

fn start_watchdog(running: Arc<Running>, opts: &Options) {
    let timeout = opts.timeout;
    let root = opts.artifacts.clone();
    std::thread::spawn(move || {
        EXEMPT.with(|e| e.set(true));
        loop {
            std::thread::sleep(Duration::from_millis(50));
            let since = running.since_ms.load(Ordering::SeqCst);
            let over = OVER.load(Ordering::SeqCst);
            let hung = since > 0
                && running.epoch.elapsed().as_millis() as u64 > since + timeout.as_millis() as u64;
            if over || hung {
                let target = *running.target.lock().unwrap_or_else(|e| e.into_inner());
                let input = running
                    .input
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .clone();
                let what = if over { "oom" } else { "timeout" };
                let path = save_artifact(&root, target, what, &input);
                eprintln!(
                    "{target}: {} on an input of {} bytes, saved to {}",
                    if over {
                        format!(
                            "the heap passed the limit of {} MB",
                            LIMIT.load(Ordering::Relaxed) >> 20
                        )
                    } else {
                        format!("an input ran longer than {} s", timeout.as_secs_f64())
                    },
                    input.len(),
                    path.display()
                );
                std::process::exit(if over { 3 } else { 2 });
            }
        }
    });
}

fn load_corpus(dir: &Path) -> Vec<Vec<u8>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    files.sort();
    files
        .into_iter()
        .filter(|p| p.is_file())
        .filter_map(|p| std::fs::read(p).ok())
        .collect()
}

/// Inputs kept bigger than this are cut: the readers' limits are tested by the server's own
/// tests, and huge inputs only slow the search.
const MAX_INPUT: usize = 64 << 10;
const MAX_CORPUS: usize = 2_000;
const MAX_OUTCOMES: usize = 100_000;
const MAX_SAVED: usize = 100;

struct Stats {
    execs: u64,
    outcomes: usize,
    corpus: usize,
    saved: usize,
    slowest: Duration,
    /// The most heap one input took (bytes above what the harness held), and that input.
    heaviest: (usize, Vec<u8>),
    failure: Option<String>,
}

thread_local! {
    static PANIC_MESSAGE: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

fn fuzz(target: &'static Target, opts: &Options, running: &Running) -> Stats {
    let dir = opts.corpus.join(target.name);
    let mut corpus = load_corpus(&dir);
    if corpus.is_empty() {
        corpus.push(Vec::new());
    }
    *running.target.lock().unwrap_or_else(|e| e.into_inner()) = target.name;
    // Each target its own stream of the one seed, so runs of one target or of all agree.
    let salt = target.name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    let mut rng = StdRng::seed_from_u64(opts.seed ^ salt);
    let mut outcomes = HashSet::new();
    let mut stats = Stats {
        execs: 0,
        outcomes: 0,
        corpus: 0,
        saved: 0,
        slowest: Duration::ZERO,
        heaviest: (0, Vec::new()),
        failure: None,
    };
    let deadline = Instant::now() + Duration::from_secs_f64(opts.seconds);
    // Seeds first, unmutated: each must run cleanly too.
    let mut queue: Vec<Vec<u8>> = corpus.clone();
    let mut entropy = vec![0u8; 4096];
    while Instant::now() < deadline || !queue.is_empty() {
        let input = match queue.pop() {
            Some(seed) => seed,
            None => {
                rng.fill_bytes(&mut entropy);
                let mut u = Unstructured::new(&entropy);
                let base = &corpus[index(&mut u, corpus.len())];
                let other = &corpus[index(&mut u, corpus.len())];
                let mut data = base.clone();
                let rounds = 1 + index(&mut u, 8);
                for _ in 0..rounds {
                    mutate_once(&mut u, &mut data, other, target);
                    data.truncate(MAX_INPUT);
                }
                data
            }
        };
        let text = String::from_utf8_lossy(&input).into_owned();
        *running.input.lock().unwrap_or_else(|e| e.into_inner()) = input.clone();
        let started = Instant::now();
        let live_before = LIVE.load(Ordering::Relaxed);
        INPUT_PEAK.store(live_before, Ordering::Relaxed);
        running.since_ms.store(
            running.epoch.elapsed().as_millis() as u64 + 1,
            Ordering::SeqCst,
        );
        let result = std::panic::catch_unwind(AssertUnwindSafe(|| (target.run)(&text)));
        running.since_ms.store(0, Ordering::SeqCst);
        stats.slowest = stats.slowest.max(started.elapsed());
        let took = INPUT_PEAK
            .load(Ordering::Relaxed)
            .saturating_sub(live_before);
        if took > stats.heaviest.0 {
            stats.heaviest = (took, input.clone());
        }
        stats.execs += 1;
        match result {
            Ok(outcome) => {
                // Bounded: past MAX_OUTCOMES classes the set stops growing (the harness's
                // own heap stays small beside the target's).
                let new = outcomes.len() < MAX_OUTCOMES && outcomes.insert(outcome);
                if new && corpus.len() < MAX_CORPUS {
                    if opts.save && stats.saved < MAX_SAVED && !corpus.contains(&input) {
                        let _ = std::fs::create_dir_all(&dir);
                        let _ =
                            std::fs::write(dir.join(format!("found-{}", hash_of(&input))), &input);
                        stats.saved += 1;
                    }
                    corpus.push(input);
                }
            }
            Err(_) => {
                let message = PANIC_MESSAGE
                    .with(|m| m.borrow_mut().take())
                    .unwrap_or_else(|| "panic".into());
                let path = save_artifact(&opts.artifacts, target.name, "crash", &input);
                stats.failure = Some(format!(
                    "panicked ({message}) on an input of {} bytes, saved to {}",
                    input.len(),
                    path.display()
                ));
                break;
            }
        }
    }
    stats.outcomes = outcomes.len();
    stats.corpus = corpus.len();
    stats
}

fn usage() -> ExitCode {
    eprintln!(
        "usage: paracal-fuzz list\n       paracal-fuzz run TARGET...|all [--seconds N] [--seed N] \
         [--timeout-s N] [--memory-mb N] [--save] [--corpus DIR] [--artifacts DIR]\n       paracal-fuzz replay TARGET FILE..."
    );
    ExitCode::from(2)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(command) = args.first() else {
        return usage();
    };
    match command.as_str() {
        "list" => {
            for t in TARGETS {
                println!("{:<18} {}", t.name, t.reads);
            }
            ExitCode::SUCCESS
        }
        "replay" => replay(&args[1..]),
        "run" => run(&args[1..]),
        _ => usage(),
    }
}

fn find(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

fn default_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs the given files through a target once each (a saved crash, after a fix).
fn replay(args: &[String]) -> ExitCode {
    let Some(target) = args.first().and_then(|n| find(n)) else {
        eprintln!("replay: name a target (paracal-fuzz list)");
        return ExitCode::from(2);
    };
    for file in &args[1..] {
        match std::fs::read(file) {
            Ok(data) => println!("{file}: {}", (target.run)(&String::from_utf8_lossy(&data))),
            Err(e) => {
                eprintln!("{file}: {e}");
                return ExitCode::from(2);
            }
        }
    }
    ExitCode::SUCCESS
}

fn run(args: &[String]) -> ExitCode {
    let mut opts = Options {
        seconds: 10.0,
        seed: 1,
        timeout: Duration::from_secs(10),
        memory_bytes: 2 << 30,
        save: false,
        corpus: default_root().join("corpus"),
        artifacts: default_root().join("artifacts"),
    };
    let mut names = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |flag: &str| -> Result<String, String> {
            it.next()
                .cloned()
                .ok_or_else(|| format!("{flag} needs a value"))
        };
        let parsed: Result<(), String> = match a.as_str() {
            "--seconds" => value(a).and_then(|v| {
                v.parse()
                    .map(|x| opts.seconds = x)
                    .map_err(|e| format!("--seconds: {e}"))
            }),
            "--seed" => value(a).and_then(|v| {
                v.parse()
                    .map(|x| opts.seed = x)
                    .map_err(|e| format!("--seed: {e}"))
            }),
            "--timeout-s" => value(a).and_then(|v| {
                v.parse()
                    .map(|x: f64| opts.timeout = Duration::from_secs_f64(x))
                    .map_err(|e| format!("--timeout-s: {e}"))
            }),
            "--memory-mb" => value(a).and_then(|v| {
                v.parse()
                    .map(|x: usize| opts.memory_bytes = x << 20)
                    .map_err(|e| format!("--memory-mb: {e}"))
            }),
            "--corpus" => value(a).map(|v| opts.corpus = PathBuf::from(v)),
            "--artifacts" => value(a).map(|v| opts.artifacts = PathBuf::from(v)),
            "--save" => {
                opts.save = true;
                Ok(())
            }
            "all" => {
                names.extend(TARGETS.iter().map(|t| t.name.to_string()));
                Ok(())
            }
            n if find(n).is_some() => {
                names.push(n.to_string());
                Ok(())
            }
            other => Err(format!(
                "unknown target or option '{other}' (paracal-fuzz list)"
            )),
        };
        if let Err(e) = parsed {
            eprintln!("paracal-fuzz: {e}");
            return ExitCode::from(2);
        }
    }
    if names.is_empty() {
        return usage();
    }
    std::panic::set_hook(Box::new(|info| {
        let message = info.to_string();
        PANIC_MESSAGE.with(|m| *m.borrow_mut() = Some(message));
    }));
    let running = Arc::new(Running {
        target: Mutex::new("-"),
        input: Mutex::new(Vec::new()),
        since_ms: AtomicU64::new(0),
        epoch: Instant::now(),
    });
    start_watchdog(running.clone(), &opts);
    let mut failed = false;
    println!(
        "{:<18} {:>9} {:>8} {:>8} {:>7} {:>10} {:>9} {:>12}",
        "target", "execs", "exec/s", "outcomes", "corpus", "slowest ms", "peak MB", "input max MB"
    );
    for name in &names {
        let Some(target) = find(name) else { continue };
        PEAK.store(LIVE.load(Ordering::Relaxed), Ordering::Relaxed);
        // The limit counts what the target adds to what the harness holds.
        LIMIT.store(
            LIVE.load(Ordering::Relaxed) + opts.memory_bytes,
            Ordering::Relaxed,
        );
        let started = Instant::now();
        let stats = fuzz(target, &opts, &running);
        LIMIT.store(usize::MAX, Ordering::Relaxed);
        let secs = started.elapsed().as_secs_f64();
        println!(
            "{:<18} {:>9} {:>8.0} {:>8} {:>7} {:>10.1} {:>9.1} {:>12.1}",
            target.name,
            stats.execs,
            stats.execs as f64 / secs.max(1e-9),
            stats.outcomes,
            stats.corpus,
            stats.slowest.as_secs_f64() * 1e3,
            PEAK.load(Ordering::Relaxed) as f64 / (1 << 20) as f64,
            stats.heaviest.0 as f64 / (1 << 20) as f64,
        );
        // The input that took the most heap, kept for a look (a reader that allocates far
        // more than its input is worth knowing about before it is a limit).
        if stats.heaviest.0 > 64 << 20 {
            let path = save_artifact(&opts.artifacts, target.name, "heaviest", &stats.heaviest.1);
            eprintln!(
                "{}: one input of {} bytes took {:.0} MB of heap, saved to {}",
                target.name,
                stats.heaviest.1.len(),
                stats.heaviest.0 as f64 / (1 << 20) as f64,
                path.display()
            );
        }
        if let Some(f) = stats.failure {
            eprintln!("{}: {f}", target.name);
            failed = true;
        }
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
