//! The README's two commands, `cargo test --workspace` and `cargo run -- ...`, share one build
//! of the dependencies: every package both resolutions contain gets the same features in
//! each (cargo builds a package again, and everything that depends on it, for every distinct
//! feature set). The test build adds the dev-dependencies, which may switch features on that
//! the plain build does not; `Cargo.toml` asks for those in `[dependencies]` too. The Python
//! extension (`python/`, built by maturin as `-p psac-python` in the same profile) shares the
//! build the same way.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// `package version` → its features, in `cargo tree`'s resolution of `args`.
fn features(args: &[&str]) -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["tree", "--offline", "--prefix", "none", "-f", "{p}|{f}"])
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo tree {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut map: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Some((package, feats)) = line.split_once('|') else {
            continue;
        };
        // "name vX.Y.Z (path)" or "... (*)": the name and version identify it.
        let id: String = package
            .split_whitespace()
            .take(2)
            .collect::<Vec<_>>()
            .join(" ");
        let feats = feats.trim_end_matches(" (*)");
        map.entry(id)
            .or_default()
            .extend(feats.split(',').filter(|f| !f.is_empty()).map(String::from));
    }
    map
}

/// The packages whose features differ between the resolutions `a` and `b`.
fn differing(
    a: &BTreeMap<String, BTreeSet<String>>,
    b: &BTreeMap<String, BTreeSet<String>>,
) -> Vec<String> {
    b.iter()
        .filter_map(|(p, f)| {
            let t = a.get(p)?;
            (t != f).then(|| {
                format!(
                    "{p}: only in the first {:?}, only in the second {:?}",
                    t.difference(f).collect::<Vec<_>>(),
                    f.difference(t).collect::<Vec<_>>()
                )
            })
        })
        .collect()
}

#[test]
fn the_python_extension_reuses_the_test_build() {
    let test = features(&["--workspace", "-e", "normal,build,dev"]);
    let ext = features(&["-p", "psac-python", "-e", "normal,build"]);
    assert!(
        ext.len() > 100,
        "the extension lists the stack: {}",
        ext.len()
    );
    assert!(
        ext.keys().any(|p| p.starts_with("pyo3 ")),
        "the extension's resolution has pyo3"
    );
    let differ = differing(&test, &ext);
    assert!(
        differ.is_empty(),
        "maturin would build these (and what depends on them) a second time:\n{}",
        differ.join("\n")
    );
}

#[test]
fn the_test_build_and_the_run_build_resolve_the_same_features() {
    let test = features(&["--workspace", "-e", "normal,build,dev"]);
    let run = features(&["-p", "psac", "-e", "normal,build"]);
    assert!(
        run.len() > 100,
        "the run resolution lists the stack: {}",
        run.len()
    );
    let differ = differing(&test, &run);
    assert!(
        differ.is_empty(),
        "`cargo run` would build these (and what depends on them) a second time:\n{}",
        differ.join("\n")
    );
}
