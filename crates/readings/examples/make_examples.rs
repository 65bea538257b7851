//! Regenerates `config/examples/{standard,extended}-plan.csv` and their `.truth.json` side files
//! from the solver's seeded simulation: `cargo run -p trical-readings --example make_examples`.
//! A test (`tests/examples.rs`) checks the shipped files equal what this writes.

use std::path::PathBuf;

fn main() -> std::io::Result<()> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/examples");
    std::fs::create_dir_all(&dir)?;
    for (name, plan) in [
        ("standard", trical_solver::TestPlan::standard()),
        ("extended", trical_solver::TestPlan::extended()),
    ] {
        let (csv, truth) = trical_readings::examples::render(&plan);
        std::fs::write(dir.join(format!("{name}-plan.csv")), csv)?;
        std::fs::write(dir.join(format!("{name}-plan.truth.json")), truth)?;
        println!("wrote {}", dir.join(format!("{name}-plan.csv")).display());
    }
    Ok(())
}
