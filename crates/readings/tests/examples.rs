//! The shipped example files are exactly what the project's own simulation writes.

use std::path::PathBuf;

#[test]
fn shipped_examples_are_the_simulations_output() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/examples");
    for (name, plan) in [
        ("standard", trical_solver::TestPlan::standard()),
        ("extended", trical_solver::TestPlan::extended()),
    ] {
        let (csv, truth) = trical_readings::examples::render(&plan);
        let shipped = std::fs::read_to_string(dir.join(format!("{name}-plan.csv"))).unwrap();
        assert_eq!(
            shipped, csv,
            "{name}-plan.csv is stale: run cargo run -p trical-readings --example make_examples"
        );
        let shipped_truth =
            std::fs::read_to_string(dir.join(format!("{name}-plan.truth.json"))).unwrap();
        assert_eq!(shipped_truth, truth);
        assert_eq!(
            trical_readings::parse(shipped.as_bytes())
                .unwrap()
                .readings
                .len(),
            plan.stops.len()
        );
    }
}
