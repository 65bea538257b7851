//! Memory in the runs executed: `RUNS` standard calibrations (default 1000, `TRICAL_RUNS`
//! overrides) back to back in one daemon on the simulated bench at its fastest (motorised
//! stage, no settle, the shortest integration), printing the process's resident set every
//! `EVERY` runs and, at the end, RSS after the last run against RSS after run `EVERY`.
//!
//!     cargo bench -p tricald --bench memory            # 1000 runs
//!     TRICAL_RUNS=200 cargo bench -p tricald --bench memory
//!     TRICAL_HEAP=1 TRICAL_RUNS=300 cargo bench -p tricald --bench memory   # + live heap (dhat)
//!
//! With `TRICAL_HEAP=1` the heap is profiled (dhat): each line adds the live heap's bytes and
//! blocks, which tell a leak (the live heap grows with the runs) from the allocator's retained
//! pages (RSS grows, the live heap does not); `dhat-heap.json` is written at the end for
//! dhat's viewer (where each live block was allocated).

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use trical_proto::v1 as pb;

use common::{bench, client, config, config_text, operate, Stand};

#[global_allocator]
static ALLOC: dhat::Alloc = dhat::Alloc;

/// Runs between two prints.
const EVERY: usize = 100;

/// The process's resident set, kB (`VmRSS` of `/proc/self/status`).
fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        })
        .expect("VmRSS in /proc/self/status (Linux)")
}

fn main() {
    // As the daemon's binary does (`TRICAL_ARENAS=default` leaves glibc's default, to compare).
    if std::env::var("TRICAL_ARENAS").as_deref() != Ok("default") {
        tricald::ops::memory::limit_malloc_arenas();
    }
    let runs: usize = std::env::var("TRICAL_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let every = std::env::var("TRICAL_EVERY")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(EVERY)
        .min(runs.max(1));
    let heap = std::env::var("TRICAL_HEAP").is_ok_and(|v| v == "1");
    let _profiler = heap.then(dhat::Profiler::new_heap);
    let heap_text = || {
        if heap {
            let s = dhat::HeapStats::get();
            format!(" {:>10} {:>8}", s.curr_bytes, s.curr_blocks)
        } else {
            String::new()
        }
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let dir = tempfile::tempdir().unwrap();
        let bench = bench(dir.path(), Stand::Motorised);
        let text = config_text(Stand::Motorised, "")
            .replace("nplc = 1.0", "nplc = 0.02")
            .replace("samples_per_stop = 5", "samples_per_stop = 2")
            .replace("stillness_window_s = 0.02", "stillness_window_s = 0.001");
        let config = config(dir.path(), &text);
        let daemon = common::daemon(&config, &bench).await;
        let mut api = client(&daemon).await;
        println!(
            "runs  rss_kB  s_per_run{}",
            if heap { " heap_bytes heap_blocks" } else { "" }
        );
        let started = Instant::now();
        let mut at_every = None;
        let mut last = 0;
        for i in 1..=runs {
            let run = api
                .start_run(pb::StartRunRequest {
                    unit_serial: format!("SN-MEM-{i}"),
                    operator: "bench".into(),
                    plan: "standard".into(),
                    ..Default::default()
                })
                .await
                .unwrap()
                .into_inner();
            let events = operate(client(&daemon).await, Arc::clone(&bench), run.id.clone()).await;
            assert!(
                events.iter().any(|e| matches!(
                    e.kind,
                    Some(pb::run_event::Kind::StateChanged(s)) if s == pb::RunState::Completed as i32
                )),
                "run {i} completes"
            );
            // The last events' commit and the engine thread's end.
            tokio::time::sleep(Duration::from_millis(5)).await;
            if i % every == 0 || i == runs {
                last = rss_kb();
                if i == every {
                    at_every = Some(last);
                }
                println!(
                    "{i:>5} {last:>7} {:>9.2}{}",
                    started.elapsed().as_secs_f64() / i as f64,
                    heap_text()
                );
            }
        }
        if let Some(first) = at_every {
            println!(
                "RSS after run {runs} - RSS after run {every}: {:+.2} MB ({:+.1} kB a run; goal: within 2 MB)",
                (last as f64 - first as f64) / 1024.0,
                (last as f64 - first as f64) / (runs - every).max(1) as f64
            );
        }
        daemon.shutdown().await;
    });
}
