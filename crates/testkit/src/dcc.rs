//! Checks of a written Digital Calibration Certificate with tools independent of the
//! project's own XML writer: `xmllint` (Debian's `libxml2-utils`, which
//! `scripts/install-test-deps.sh` installs) validates against the PTB's DCC 3.3.0 schema and
//! reads values back by XPath.
//!
//! The schema is the repository's copy, `tests/schemas/dcc/v3.3.0/dcc.xsd` (with the D-SI and
//! signature schemas it imports), or the file `TRICAL_DCC_SCHEMA` names. Validation is always
//! against it: a missing schema fails the test, saying where it should be.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The DCC schema: `TRICAL_DCC_SCHEMA`, else the repository's copy.
pub fn dcc_schema() -> PathBuf {
    if let Ok(path) = std::env::var("TRICAL_DCC_SCHEMA") {
        return PathBuf::from(path);
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/schemas/dcc/v3.3.0/dcc.xsd")
}

fn xmllint(args: &[&str]) -> Output {
    Command::new("xmllint")
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run xmllint ({e}): install libxml2-utils (scripts/install-test-deps.sh)")
        })
}

/// Panics unless `path` validates against the DCC schema.
pub fn validate_dcc(path: &Path) {
    if let Err(why) = check_dcc(path) {
        panic!("{why}");
    }
}

/// Whether `path` validates against the DCC schema: `Err` with xmllint's words when it does
/// not. Panics when the schema is missing or xmllint cannot run.
pub fn check_dcc(path: &Path) -> Result<(), String> {
    let xsd = dcc_schema();
    assert!(
        xsd.is_file(),
        "the DCC schema is not at {} (the repository's tests/schemas/dcc, or TRICAL_DCC_SCHEMA)",
        xsd.display()
    );
    let out = xmllint(&[
        "--noout",
        "--nonet",
        "--schema",
        xsd.to_str().expect("a UTF-8 path"),
        path.to_str().expect("a UTF-8 path"),
    ]);
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{} does not validate against {}:\n{}",
            path.display(),
            xsd.display(),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

/// The text XPath `expr` gives in `path` (write it namespace-free, with `local-name()`).
pub fn xpath(path: &Path, expr: &str) -> String {
    let out = xmllint(&["--xpath", expr, path.to_str().expect("a UTF-8 path")]);
    assert!(
        out.status.success(),
        "xpath {expr} in {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .expect("UTF-8 output")
        .trim()
        .to_string()
}
