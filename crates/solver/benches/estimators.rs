//! Speed of each estimator on the standard (54 stops) and extended (81 stops) plans, and of the
//! error budget's Monte Carlo, and of a whole `solve` with its GUM budget. Goals (issue 2): closed form under 10 us, least squares under
//! 100 us, mounting-aware under 5 ms; 10,000 mounting-aware trials under 10 s on 2 cores.
//!
//! `cargo bench -p trical-solver` (criterion's numbers), then the Monte Carlo line it prints.

use criterion::{criterion_group, criterion_main, Criterion};
use trical_solver::budget::{monte_carlo, BudgetSpec};
use trical_solver::simulate::example_test;
use trical_solver::{
    solve, ClosedForm, Estimator, LeastSquares, MountingAware, SolveOptions, SolverKind, TestPlan,
};

fn estimators(c: &mut Criterion) {
    for plan in [TestPlan::standard(), TestPlan::extended()] {
        let (_, readings) = example_test(&plan, 1);
        let estimators: Vec<Box<dyn Estimator>> = vec![
            Box::new(ClosedForm),
            Box::new(LeastSquares),
            Box::new(MountingAware::default()),
        ];
        for estimator in estimators {
            let name = format!(
                "{}/{} ({} stops)",
                estimator.kind(),
                plan.name,
                readings.len()
            );
            c.bench_function(&name, |b| {
                b.iter(|| estimator.fit(std::hint::black_box(&readings)).unwrap())
            });
            let options = SolveOptions::default();
            c.bench_function(&format!("solve with GUM budget: {name}"), |b| {
                b.iter(|| {
                    solve(
                        estimator.as_ref(),
                        std::hint::black_box(&readings),
                        &options,
                    )
                    .unwrap()
                })
            });
        }
    }
}

fn budget(c: &mut Criterion) {
    let spec = BudgetSpec::new(TestPlan::extended(), SolverKind::MountingAware);
    let trials = 10_000;
    let start = std::time::Instant::now();
    let result = monte_carlo(&spec, trials, 1).unwrap();
    let elapsed = start.elapsed();
    println!(
        "budget: {trials} mounting-aware trials on the extended plan in {:.2} s (goal < 10 s); median worst |g_p - g| {:.3e} g",
        elapsed.as_secs_f64(),
        result.worst_gravity_error_g.median
    );
    let mut group = c.benchmark_group("budget");
    group.sample_size(10);
    group.bench_function("monte carlo, 200 mounting-aware trials", |b| {
        b.iter(|| monte_carlo(&spec, 200, 1).unwrap())
    });
    group.finish();
}

criterion_group!(benches, estimators, budget);
criterion_main!(benches);
