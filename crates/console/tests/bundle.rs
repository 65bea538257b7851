//! The committed console (`dist/`) is what `web/build.mjs` makes from `web/` and `proto/` today:
//! the bundle cannot drift from the API it speaks; and the TypeScript type-checks against the
//! client generated from `proto/` (`tsc` with `web/tsconfig.json`, strict: esbuild only strips
//! types, so a renamed proto field would otherwise be `undefined` at run time). Needs Node and
//! `npm ci` in `web/` (the test-deps script does both); without them the test fails saying so.

use std::path::Path;
use std::process::Command;

#[test]
fn the_committed_bundle_equals_a_rebuild_from_proto_and_the_web_sources() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let web = crate_dir.join("web");
    assert!(
        web.join("node_modules/.bin/esbuild").exists(),
        "{} has no node_modules: run `npm ci` there (bash scripts/install-test-deps.sh does)",
        web.display()
    );
    let out = tempfile::tempdir().unwrap();
    let built = Command::new("node")
        .arg("build.mjs")
        .arg("--out")
        .arg(out.path())
        .current_dir(&web)
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run node ({e}): install Node.js 20 (apt install nodejs npm)")
        });
    assert!(
        built.status.success(),
        "node build.mjs failed:\n{}{}",
        String::from_utf8_lossy(&built.stdout),
        String::from_utf8_lossy(&built.stderr)
    );
    let mut rebuilt: Vec<String> = std::fs::read_dir(out.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    rebuilt.sort();
    let mut committed: Vec<String> = trical_console::ASSETS
        .iter()
        .map(|a| a.path.to_string())
        .collect();
    committed.sort();
    assert_eq!(
        rebuilt, committed,
        "the rebuild makes other files than dist/ holds"
    );
    // The build generated web/gen from proto/: the sources type-check against it (in this
    // test, not another: the build rewrites gen/).
    let checked = Command::new(web.join("node_modules/.bin/tsc"))
        .args(["-p", "tsconfig.json"])
        .current_dir(&web)
        .output()
        .unwrap_or_else(|e| panic!("cannot run tsc ({e}): run `npm ci` in {}", web.display()));
    assert!(
        checked.status.success(),
        "the console's TypeScript does not type-check (tsc -p tsconfig.json in {}):\n{}{}",
        web.display(),
        String::from_utf8_lossy(&checked.stdout),
        String::from_utf8_lossy(&checked.stderr)
    );
    for asset in trical_console::ASSETS {
        let fresh = std::fs::read(out.path().join(asset.path)).unwrap();
        assert!(
            fresh == asset.bytes,
            "dist/{} differs from a rebuild ({} bytes committed, {} rebuilt): run \
             `node build.mjs` in crates/console/web and commit dist/",
            asset.path,
            asset.bytes.len(),
            fresh.len()
        );
    }
}

#[test]
fn the_first_load_stays_under_500_kb() {
    let bytes = trical_console::first_load_bytes();
    assert!(
        bytes > 10_000,
        "the console is suspiciously small: {bytes} bytes"
    );
    assert!(
        bytes <= 500_000,
        "the console's first load is {bytes} bytes, above 500 kB"
    );
}
