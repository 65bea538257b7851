//! The console's benchmark (issue 27): event-to-screen latency with many pages open during a
//! run, and the first load's size. `cargo bench -p trical --bench console`
//! (TRICAL_PAGES, default 20; TRICAL_TIME_SCALE, default 0.002 wall s per simulated s).
//!
//! The daemon runs in this process on the simulated bench; its own gRPC client watches the run
//! and stamps each event as it arrives (the event is published once it is journaled, so this is
//! the journal's moment to within the loopback's latency). Headless Chromium opens the pages,
//! each in its own browser context (one operator's browser each: over plain HTTP a browser
//! keeps at most six connections to one host, so tabs of one browser share them), and stamps
//! each event's line as it is added to the page. Latency = page stamp - client stamp, for every
//! event after all pages showed the run, on every page. Prints p50, p95 and max and their ratio
//! to the 0.5 s target; asserts nothing.

use std::collections::HashMap;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use trical_proto::v1 as pb;
use trical_proto::v1::bench_client::BenchClient;
use trical_proto::v1::run_event::Kind;
use tricald::api::server::{start, StartOptions};
use tricald::config::Config;

const TARGET_P95_S: f64 = 0.5;
const TARGET_FIRST_LOAD_BYTES: f64 = 500_000.0;

fn now_ms() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
        * 1e3
}

fn config(dir: &std::path::Path, time_scale: f64) -> Config {
    std::fs::write(
        dir.join("sim-bench.toml"),
        format!("time_scale = {time_scale}\nseed = 5\n[operator]\ndelay_s = 0.0\n"),
    )
    .unwrap();
    let text = format!(
        "[storage]\ndata_dir = \"data\"\n[stand]\nkind = \"manual\"\nstillness_window_s = 0.05\n\
         [instruments]\nvoltmeter_mode = \"three-dmm\"\nnplc = 1.0\nsamples_per_stop = 5\n\
         dmm_x = {{ port = \"sim:dmm_x\" }}\ndmm_y = {{ port = \"sim:dmm_y\" }}\n\
         dmm_z = {{ port = \"sim:dmm_z\" }}\nreadout = {{ port = \"sim:readout\", style = \"nd28x\" }}\n\
         [plan]\nsettle_s = 0.0\n[sim]\nconfig = \"sim-bench.toml\"\ntime_scale = {time_scale}\n"
    );
    let path = dir.join("tricald.toml");
    std::fs::write(&path, text).unwrap();
    Config::load(&path).unwrap()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    tricald::ops::memory::limit_malloc_arenas();
    let pages: usize = std::env::var("TRICAL_PAGES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let time_scale: f64 = std::env::var("TRICAL_TIME_SCALE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.002);
    let dir = tempfile::tempdir().unwrap();
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let daemon = runtime
        .block_on(start(
            &config(dir.path(), time_scale),
            StartOptions {
                listen: Some("127.0.0.1:0".parse().unwrap()),
                web_listen: Some("127.0.0.1:0".parse().unwrap()),
                ..Default::default()
            },
        ))
        .unwrap();
    let url = daemon.web_url.clone().unwrap();
    let addr = format!("http://{}", daemon.addr);
    let mut client = runtime.block_on(BenchClient::connect(addr)).unwrap();
    let run = runtime
        .block_on(client.start_run(pb::StartRunRequest {
            unit_serial: "BENCH-CONSOLE".into(),
            operator: "benchmark".into(),
            plan: "standard".into(),
            ..Default::default()
        }))
        .unwrap()
        .into_inner();

    // The pages open while the run waits at its first mounting prompt.
    let ready = dir.path().join("ready");
    let script = {
        let (url, id, ready) = (url.clone(), run.id.clone(), ready.clone());
        std::thread::spawn(move || {
            trical_testkit::browser::run_script(
                "latency.mjs",
                &[
                    ("CONSOLE_URL", url.as_str()),
                    ("RUN_ID", id.as_str()),
                    ("PAGES", pages.to_string().as_str()),
                    ("READY_FILE", ready.to_str().unwrap()),
                ],
            )
        })
    };
    while !ready.exists() {
        assert!(!script.is_finished(), "the pages' script ended early");
        std::thread::sleep(Duration::from_millis(50));
    }
    let ready_seq: u64 = std::fs::read_to_string(&ready)
        .unwrap()
        .trim()
        .parse()
        .unwrap();

    // The reference client: stamps each event, answers the mounting prompts.
    let arrived: HashMap<u64, f64> = runtime.block_on(async {
        let mut stream = client
            .watch_run(pb::WatchRunRequest {
                run_id: run.id.clone(),
                after_seq: 0,
                approach: false,
            })
            .await
            .unwrap()
            .into_inner();
        let mut arrived = HashMap::new();
        while let Some(event) = stream.message().await.unwrap() {
            arrived.insert(event.seq, now_ms());
            if let Some(Kind::Prompt(p)) = &event.kind {
                if p.kind == "mount" {
                    client
                        .respond_prompt(pb::RespondPromptRequest {
                            run_id: run.id.clone(),
                            prompt_id: p.prompt_id.clone(),
                            accept: true,
                            note: String::new(),
                        })
                        .await
                        .unwrap();
                }
            }
        }
        arrived
    });
    let shown = script.join().unwrap();
    runtime.block_on(daemon.shutdown());

    let mut latencies_s = Vec::new();
    let mut missing = 0usize;
    for page in shown["seen"].as_array().unwrap() {
        let page = page.as_object().unwrap();
        for (&seq, &at) in &arrived {
            if seq <= ready_seq {
                continue;
            }
            match page.get(&seq.to_string()).and_then(|v| v.as_f64()) {
                // Raw: a page may see an event before the daemon's own client does (two
                // clients of one stream), which is a negative latency; it is counted and
                // kept, not clamped.
                Some(on_screen) => latencies_s.push((on_screen - at) / 1e3),
                None => missing += 1,
            }
        }
    }
    latencies_s.sort_by(f64::total_cmp);
    let negative = latencies_s.iter().filter(|l| **l < 0.0).count();
    let most_negative = latencies_s.first().copied().unwrap_or(0.0).min(0.0);
    // A missing event never reached the screen: it counts as slower than every sample.
    let mut with_missing = latencies_s.clone();
    with_missing.extend(std::iter::repeat_n(f64::INFINITY, missing));
    let (p50, p95, max) = (
        percentile(&latencies_s, 0.5),
        percentile(&latencies_s, 0.95),
        *latencies_s.last().unwrap(),
    );
    let p95_with_missing = percentile(&with_missing, 0.95);
    let first_load = shown["firstLoad"].as_object().unwrap();
    let page_bytes: f64 = ["/", "/console.js", "/console.css"]
        .iter()
        .filter_map(|p| first_load.get(*p).and_then(|v| v.as_f64()))
        .sum();
    let all_bytes: f64 = first_load.values().filter_map(|v| v.as_f64()).sum();
    println!(
        "console: {pages} pages, {} events each after they opened ({} samples, {missing} missing)",
        arrived.keys().filter(|s| **s > ready_seq).count(),
        latencies_s.len()
    );
    println!(
        "event to screen: p50 {:.3} s, p95 {:.3} s ({:.2}x the 0.5 s target), max {:.3} s; \
         {negative} negative samples (down to {most_negative:.3} s, the page ahead of the \
         daemon's own client); p95 counting the {missing} missing as never shown: {}",
        p50,
        p95,
        p95 / TARGET_P95_S,
        max,
        if p95_with_missing.is_finite() {
            format!("{p95_with_missing:.3} s")
        } else {
            "infinite".to_owned()
        }
    );
    println!(
        "first load: {:.0} kB (page, script, style; {:.2}x the 500 kB target), {:.0} kB with the \
         first calls",
        page_bytes / 1e3,
        page_bytes / TARGET_FIRST_LOAD_BYTES,
        all_bytes / 1e3
    );
}
