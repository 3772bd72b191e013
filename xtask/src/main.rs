//! Build tasks, run as `cargo xtask <task>` (alias in `.cargo/config.toml`):
//!
//! - `web`: builds the dashboard's wasm module (`web/`) for `wasm32-unknown-unknown` in
//!   release and writes it with its JavaScript glue to `static/pkg/`. The glue comes from the
//!   `wasm-bindgen-cli-support` library at exactly the `wasm-bindgen` version in Cargo.lock
//!   (both pinned with `=`), so no separately installed `wasm-bindgen` binary can disagree.
//! - `dashboard [serve options]`: `web`, then `paracal serve` in release with the options.
//!
//! - `structure [--update]`: the size and import checks of issue 16 ([`structure`]).
//!
//! The wasm32 target is installed with rustup when missing.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};

mod structure;

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let task = args.next().unwrap_or_default();
    let rest: Vec<String> = args.collect();
    match task.as_str() {
        "web" => web(),
        "dashboard" => {
            web()?;
            serve(&rest)
        }
        "structure" => {
            if structure::run(&root(), rest.iter().any(|a| a == "--update"))? {
                Ok(())
            } else {
                std::process::exit(1)
            }
        }
        _ => {
            eprintln!(
                "usage: cargo xtask web                    build the dashboard into static/pkg\n       \
                 cargo xtask dashboard [options]   build it and run `paracal serve [options]`\n       \
                 cargo xtask structure [--update]  function, file and import checks (issue 16)"
            );
            std::process::exit(2)
        }
    }
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace")
        .to_path_buf()
}

fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"))
}

fn cargo() -> Command {
    let mut c = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    c.current_dir(root());
    c
}

fn ensure_wasm_target() -> Result<()> {
    let out = Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output();
    let installed = match out {
        Ok(o) => String::from_utf8_lossy(&o.stdout)
            .lines()
            .any(|l| l.trim() == "wasm32-unknown-unknown"),
        // Without rustup, trust that the toolchain has the target; cargo says if not.
        Err(_) => return Ok(()),
    };
    if !installed {
        eprintln!("== installing the wasm32-unknown-unknown target");
        let ok = Command::new("rustup")
            .args(["target", "add", "wasm32-unknown-unknown"])
            .status()?
            .success();
        if !ok {
            bail!("rustup target add wasm32-unknown-unknown failed");
        }
    }
    Ok(())
}

fn web() -> Result<()> {
    ensure_wasm_target()?;
    eprintln!("== building web/ for wasm32-unknown-unknown (release)");
    let ok = cargo()
        .args([
            "build",
            "-p",
            "paracal-web",
            "--lib",
            "--target",
            "wasm32-unknown-unknown",
            "--release",
        ])
        .status()
        .context("running cargo")?
        .success();
    if !ok {
        bail!("building the wasm module failed");
    }
    let wasm = target_dir().join("wasm32-unknown-unknown/release/paracal_web.wasm");
    let out = root().join("static/pkg");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    eprintln!("== wasm-bindgen glue -> {}", out.display());
    wasm_bindgen_cli_support::Bindgen::new()
        .input_path(&wasm)
        .web(true)?
        .typescript(false)
        .omit_default_module_path(false)
        .generate(&out)
        .with_context(|| format!("generating the glue for {}", wasm.display()))?;
    let size = std::fs::metadata(out.join("paracal_web_bg.wasm"))?.len();
    eprintln!("== static/pkg/paracal_web_bg.wasm: {size} bytes");
    Ok(())
}

fn serve(args: &[String]) -> Result<()> {
    let status = cargo()
        .args(["run", "--release", "-p", "paracal", "--", "serve"])
        .args(args)
        .status()
        .context("running cargo")?;
    if !status.success() {
        bail!("paracal serve exited with {status}");
    }
    Ok(())
}
