//! The daemon's benchmarks (issue 4). A plain binary (`harness = false`) that prints numbers and
//! ratios; `cargo bench -p tricald --bench daemon` runs the full version (about a minute and a
//! half), `cargo test --benches` one fast run with three watchers that only checks the machinery
//! works (a few seconds).
//!
//! 1. Sequencing overhead: a full standard run (54 stops) on the simulated bench with a real
//!    integration time, the manual stand, this program playing the operator through the API
//!    (as the tests do), settle 0. The run's wall time (StartRun sent to the COMPLETED event
//!    received) over the time the run has to take: per stop the integration of one `READ?`
//!    (samples x NPLC / 50 s x time_scale; the three meters read in parallel count once) plus
//!    the stillness window (a real wait of the engine, so counted as required). Goal <= 1.05.
//!    The time between events, as this client sees them, splits the overhead by phase, and a
//!    driver-level measurement of `READ?` and of an encoder reading on a separate simulated
//!    bench tells the sim's and the drivers' share from the engine's.
//! 2. The same run with 100 more gRPC clients (one connection each) streaming `WatchRun` from
//!    `after_seq` 0 and reading every event. Goal: the wall time < 5 % above run 1. A third run
//!    without watchers shows the run-to-run noise, and the CPU time of the process (with the
//!    watchers' client side on their own runtime, told apart by thread name) what the watchers
//!    cost the daemon whatever the machine's load.
//! 3. Peak RSS: `VmHWM` of this process after the in-process runs (daemon, sim, 101 clients:
//!    an upper bound), and of the real `tricald` binary (`CARGO_BIN_EXE_tricald`, built by
//!    `cargo bench` in the bench profile) running the same run with `[sim]` starting the bench
//!    itself and its simulated operator turning the head. Goal < 50 MB.

#[path = "../tests/common/mod.rs"]
mod common;

use std::collections::BTreeMap;
use std::io::BufRead;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tonic::transport::Channel;
use trical_instruments::{
    AngleReadout, Dmm34401a, Dmm34401aOptions, NdReadout, NdReadoutOptions, NdStyle, Voltmeter,
};
use trical_proto::v1 as pb;
use trical_proto::v1::bench_client::BenchClient;
use trical_sim::{RunningBench, SimBench, SimConfig};
use trical_solver::Mounting;

/// The stops of the standard plan.
const STOPS: usize = 54;

/// How the bench is timed.
#[derive(Debug, Clone, Copy)]
struct Params {
    /// Wall seconds per simulated second.
    time_scale: f64,
    /// Integration time per sample, power-line cycles (50 Hz).
    nplc: f64,
    /// Samples per stop (one `READ?` per meter).
    samples: u32,
    /// The engine's stillness window, wall seconds.
    stillness_s: f64,
    /// Extra `WatchRun` clients in run 2.
    watchers: usize,
    /// The full version: runs 1, 2 and 3 and the real binary (else only run 2, for a check).
    full: bool,
}

impl Params {
    /// Wall seconds of one stop's `READ?` (the three meters integrate at the same time).
    fn integration_s(&self) -> f64 {
        f64::from(self.samples) * self.nplc / 50.0 * self.time_scale
    }

    /// Wall seconds a stop has to take: integration, stillness window, settle (0).
    fn required_per_stop_s(&self) -> f64 {
        self.integration_s() + self.stillness_s
    }

    fn config_text(&self, sim_file: &str) -> String {
        format!(
            r#"
[server]
listen = "127.0.0.1:0"
[storage]
data_dir = "data"
[stand]
kind = "manual"
stillness_window_s = {stillness}
[instruments]
voltmeter_mode = "three-dmm"
nplc = {nplc}
samples_per_stop = {samples}
dmm_x = {{ port = "sim:dmm_x" }}
dmm_y = {{ port = "sim:dmm_y" }}
dmm_z = {{ port = "sim:dmm_z" }}
readout = {{ port = "sim:readout", style = "nd28x" }}
[plan]
settle_s = 0.0
[faults]
backoff_initial_s = 0.02
backoff_max_s = 0.2
suspend_limit_s = 3.0
[sim]
{sim_file}
time_scale = {time_scale}
[log]
level = "warn"
"#,
            stillness = self.stillness_s,
            nplc = self.nplc,
            samples = self.samples,
            time_scale = self.time_scale,
        )
    }
}

/// A simulated bench like the tests' (noise, no bench errors, no operator delay) at
/// `time_scale`.
fn sim_bench(dir: &Path, time_scale: f64) -> Arc<RunningBench> {
    let mut config = SimConfig::for_tests(time_scale);
    config.block.noise_v = 2e-6;
    config.links_dir = Some(dir.join("links"));
    Arc::new(SimBench::start(config).expect("the simulated bench starts"))
}

// Phases of a run, by the events that open them (as this client receives them).
const P_START: &str = "StartRun -> first stop started";
const P_TO_PROMPT: &str = "stop started -> turn prompt (angle read, state + prompt committed)";
const P_TURN: &str = "turn prompt -> head still (encoder polling + stillness window)";
const P_MEASURE: &str = "head still -> stop recorded (2 angle reads, 3 x READ?, journal)";
const P_NO_PROMPT: &str = "whole stop with the head already there (no turn prompt)";
const P_AFTER: &str = "stop recorded -> next stop started";
const P_MOUNT: &str = "mount prompt -> next stop started (operator round trip)";
const P_SOLVE: &str = "last stop recorded -> COMPLETED (solve, result)";

/// What one client saw of a run, with its own clock.
#[derive(Debug, Default)]
struct Timeline {
    /// StartRun sent to the COMPLETED event received.
    wall: Duration,
    /// CPU time over the run of the daemon's process, seconds (in-process: this whole
    /// process, daemon, sim and clients).
    cpu_s: f64,
    /// Of that, the CPU time of the extra watchers' client side (their own runtime's threads).
    watcher_cpu_s: f64,
    events: usize,
    stops_started: usize,
    stops_recorded: usize,
    turn_prompts: usize,
    mount_prompts: usize,
    faults: Vec<String>,
    /// The RespondPrompt calls' round trips.
    responds: Vec<Duration>,
    /// When each event arrived here: sequence number, kind, moment.
    arrivals: Vec<(u64, &'static str, Instant)>,
    /// Per event: its kind, and its arrival here less the moment the daemon's event log
    /// broadcast it (seen by an in-process subscriber), milliseconds; in-process daemons only.
    delivery_ms: Vec<(&'static str, f64)>,
    /// Wall time by phase, with the number of intervals.
    phases: BTreeMap<&'static str, (Duration, usize)>,
}

/// Plays the operator through the API (as `common::operate`), timing every event: with
/// `hands`, turns the simulated head to each announced angle and remounts the block; without
/// (the daemon's own simulated operator does that), only accepts the mounting prompts.
async fn operate_timed(
    mut client: BenchClient<Channel>,
    hands: Option<Arc<RunningBench>>,
    run_id: String,
    started: Instant,
) -> Timeline {
    let mut t = Timeline::default();
    let mut stream = client
        .watch_run(pb::WatchRunRequest {
            run_id: run_id.clone(),
            after_seq: 0,
            approach: false,
        })
        .await
        .expect("WatchRun")
        .into_inner();
    let mut label = P_START;
    let mut segment_start = started;
    let mut completed = None;
    while let Some(event) = stream.message().await.expect("a run event") {
        let now = Instant::now();
        t.events += 1;
        t.arrivals.push((event.seq, kind_name(&event), now));
        // Closes the running phase, counted as `closed_as`.
        let mut close = |closed_as: &'static str| {
            let entry = t.phases.entry(closed_as).or_default();
            entry.0 += now - segment_start;
            entry.1 += 1;
            segment_start = now;
        };
        match &event.kind {
            Some(pb::run_event::Kind::StopStarted(_)) => {
                t.stops_started += 1;
                let closed = if label == P_TO_PROMPT {
                    P_NO_PROMPT
                } else {
                    label
                };
                close(closed);
                label = P_TO_PROMPT;
            }
            Some(pb::run_event::Kind::Prompt(prompt)) => {
                if prompt.kind == "turn" {
                    t.turn_prompts += 1;
                    close(label);
                    label = P_TURN;
                    if let Some(bench) = &hands {
                        bench
                            .turn_head_to(prompt.target_deg)
                            .expect("turn the head");
                    }
                } else {
                    t.mount_prompts += 1;
                    close(label);
                    label = P_MOUNT;
                    if let Some(bench) = &hands {
                        bench.set_mounting(prompt.mounting.parse::<Mounting>().expect("mounting"));
                    }
                    let t0 = Instant::now();
                    client
                        .respond_prompt(pb::RespondPromptRequest {
                            run_id: run_id.clone(),
                            prompt_id: prompt.prompt_id.clone(),
                            accept: true,
                            note: "done".into(),
                        })
                        .await
                        .expect("RespondPrompt");
                    t.responds.push(t0.elapsed());
                }
            }
            Some(pb::run_event::Kind::PromptAnswered(_)) if label == P_TURN => {
                close(P_TURN);
                label = P_MEASURE;
            }
            Some(pb::run_event::Kind::StopRecorded(_)) => {
                t.stops_recorded += 1;
                let closed = if label == P_TO_PROMPT {
                    P_NO_PROMPT
                } else {
                    label
                };
                let next = if t.stops_recorded == STOPS {
                    P_SOLVE
                } else {
                    P_AFTER
                };
                close(closed);
                label = next;
            }
            Some(pb::run_event::Kind::Fault(f)) => t.faults.push(f.clone()),
            Some(pb::run_event::Kind::StateChanged(s)) => {
                let state = pb::RunState::try_from(*s).unwrap_or(pb::RunState::Unspecified);
                match state {
                    pb::RunState::Completed => {
                        close(label);
                        label = P_SOLVE;
                        completed = Some(now - started);
                    }
                    pb::RunState::Failed | pb::RunState::Aborted => {
                        panic!("the run ended {state:?}; faults: {:?}", t.faults)
                    }
                    _ => {}
                }
            }
            _ => {}
        }
    }
    t.wall = completed.expect("the run completed");
    t
}

/// A short name of an event's kind.
fn kind_name(event: &pb::RunEvent) -> &'static str {
    use pb::run_event::Kind;
    match &event.kind {
        Some(Kind::StateChanged(_)) => "state_changed",
        Some(Kind::StopStarted(_)) => "stop_started",
        Some(Kind::StopRecorded(_)) => "stop_recorded",
        Some(Kind::Prompt(p)) if p.kind == "turn" => "prompt(turn)",
        Some(Kind::Prompt(_)) => "prompt(mount)",
        Some(Kind::Fault(_)) => "fault",
        Some(Kind::Recovered(_)) => "recovered",
        Some(Kind::ResultReady(_)) => "result_ready",
        Some(Kind::PromptAnswered(_)) => "prompt_answered",
        Some(Kind::Soak(_)) => "soak",
        Some(Kind::Approved(_)) => "approved",
        Some(Kind::Warning(_)) => "warning",
        Some(Kind::StopApproach(_)) => "stop_approach",
        None => "none",
    }
}

/// One more client streaming the run's events from the start; returns how many it read.
async fn watcher(mut client: BenchClient<Channel>, run_id: String) -> usize {
    let mut stream = client
        .watch_run(pb::WatchRunRequest {
            run_id,
            after_seq: 0,
            approach: false,
        })
        .await
        .expect("WatchRun")
        .into_inner();
    let mut n = 0;
    while let Some(_event) = stream.message().await.expect("a run event") {
        n += 1;
    }
    n
}

async fn connect(addr: &str) -> BenchClient<Channel> {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        match BenchClient::connect(format!("http://{addr}")).await {
            Ok(c) => return c,
            Err(_) if Instant::now() < deadline => {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(e) => panic!("cannot connect to {addr}: {e}"),
        }
    }
}

/// Mean and largest round trip of `n` unary calls on one warm connection, milliseconds.
async fn unary_latency_ms(addr: &str, n: usize) -> (f64, f64) {
    let mut api = connect(addr).await;
    let list = pb::ListRunsRequest::default();
    api.list_runs(list.clone()).await.expect("ListRuns");
    let (mut total, mut max) = (0.0, 0.0f64);
    for _ in 0..n {
        let t0 = Instant::now();
        api.list_runs(list.clone()).await.expect("ListRuns");
        let ms = secs(t0.elapsed()) * 1e3;
        total += ms;
        max = max.max(ms);
    }
    (total / n as f64, max)
}

fn start_request(serial: &str) -> pb::StartRunRequest {
    pb::StartRunRequest {
        unit_serial: serial.into(),
        operator: "bench".into(),
        plan: "standard".into(),
        solver: String::new(),
        notes: String::new(),
        ..Default::default()
    }
}

/// One full run on `addr`, with `watchers` more clients connected beforehand; `cpu_pid` is
/// the daemon's process; `local`, the daemon when it is in this process (to time the events'
/// delivery against its event log).
async fn timed_run(
    addr: &str,
    local: Option<&Arc<tricald::api::daemon::Daemon>>,
    cpu_pid: &str,
    hands: Option<Arc<RunningBench>>,
    serial: &str,
    watchers: Option<(usize, &tokio::runtime::Handle)>,
) -> (Timeline, Vec<usize>) {
    let mut api = connect(addr).await;
    let operator = connect(addr).await;
    // The watchers live on their own runtime (threads named WATCHER_THREADS), so that their
    // client-side CPU can be told from the daemon's.
    let (count, handle) = match watchers {
        Some((n, h)) => (n, Some(h.clone())),
        None => (0, None),
    };
    let mut clients = Vec::with_capacity(count);
    if let Some(handle) = &handle {
        for _ in 0..count {
            let addr = addr.to_string();
            let client = handle.spawn(async move { connect(&addr).await });
            clients.push(client.await.expect("a watcher connects"));
        }
    }
    let watcher_cpu_before = thread_cpu_s(WATCHER_THREADS);
    let cpu_before = cpu_s(cpu_pid);
    let started = Instant::now();
    let run = api
        .start_run(start_request(serial))
        .await
        .expect("StartRun")
        .into_inner();
    assert_eq!(run.stops_total as usize, STOPS);
    // The moments the daemon's event log broadcasts the run's events (those after the
    // subscription), seen in-process without gRPC.
    let broadcast = local.map(|daemon| {
        let handle = daemon.run(&run.id).expect("the run in the daemon");
        let (_history, mut live) = handle.events.watch(u64::MAX);
        tokio::spawn(async move {
            let mut seen = BTreeMap::new();
            while let Ok(event) = live.recv().await {
                seen.insert(event.seq, Instant::now());
                if let Some(pb::run_event::Kind::StateChanged(s)) = &event.kind {
                    if *s == pb::RunState::Completed as i32 {
                        break;
                    }
                }
            }
            seen
        })
    });
    let tasks: Vec<_> = clients
        .into_iter()
        .map(|c| {
            let handle = handle.as_ref().expect("the watchers' runtime");
            handle.spawn(watcher(c, run.id.clone()))
        })
        .collect();
    let mut timeline = operate_timed(operator, hands, run.id.clone(), started).await;
    let mut seen = Vec::with_capacity(count);
    for task in tasks {
        seen.push(task.await.expect("a watcher"));
    }
    timeline.cpu_s = cpu_s(cpu_pid) - cpu_before;
    if let Some(task) = broadcast {
        let sent = task.await.expect("the local subscriber");
        timeline.delivery_ms = timeline
            .arrivals
            .iter()
            .filter_map(|(seq, kind, at)| {
                sent.get(seq)
                    .map(|s| (*kind, secs(at.duration_since(*s)) * 1e3))
            })
            .collect();
    }
    timeline.watcher_cpu_s = thread_cpu_s(WATCHER_THREADS) - watcher_cpu_before;
    let done = api
        .get_run(pb::GetRunRequest { run_id: run.id })
        .await
        .expect("GetRun")
        .into_inner();
    assert_eq!(done.state(), pb::RunState::Completed, "{}", done.last_fault);
    assert_eq!(done.stops_done as usize, STOPS);
    (timeline, seen)
}

/// The name of the threads the extra `WatchRun` clients run on.
const WATCHER_THREADS: &str = "bench-watchers";

/// User + system CPU time so far of this process's threads named `name`, seconds.
fn thread_cpu_s(name: &str) -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0.0;
    };
    tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("stat")).ok())
        .filter(|stat| {
            stat.split_once('(')
                .and_then(|(_, r)| r.rsplit_once(')'))
                .is_some_and(|(comm, _)| comm == name)
        })
        .map(|stat| stat_cpu_s(&stat))
        .sum()
}

/// User + system CPU time in a `stat` file's text, seconds (100 ticks/s).
fn stat_cpu_s(stat: &str) -> f64 {
    // The fields after the command's closing parenthesis; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

/// User + system CPU time of process `pid` (`self`: this one) so far, seconds
/// (`/proc/<pid>/stat`, 100 ticks/s).
fn cpu_s(pid: &str) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return 0.0;
    };
    // The fields after the command's closing parenthesis; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

fn report_run(name: &str, t: &Timeline, p: &Params) {
    let required = STOPS as f64 * p.required_per_stop_s();
    let wall = secs(t.wall);
    println!(
        "{name}: {} stops recorded ({} started, {} turn prompts, {} mount prompts, {} faults), \
         {} events; wall {wall:.3} s, required {required:.3} s, ratio {:.4}; CPU of the \
         daemon's process {:.2} s",
        t.stops_recorded,
        t.stops_started,
        t.turn_prompts,
        t.mount_prompts,
        t.faults.len(),
        t.events,
        wall / required,
        t.cpu_s
    );
    for f in &t.faults {
        println!("    fault: {f}");
    }
}

fn report_phases(t: &Timeline, p: &Params) {
    println!("  where the wall time goes (intervals between events as received here):");
    let order = [
        P_START,
        P_TO_PROMPT,
        P_TURN,
        P_MEASURE,
        P_NO_PROMPT,
        P_AFTER,
        P_MOUNT,
        P_SOLVE,
    ];
    for name in order {
        let Some((d, n)) = t.phases.get(name) else {
            continue;
        };
        let d = secs(*d);
        let mean_ms = d * 1e3 / (*n).max(1) as f64;
        let required_each = match name {
            P_TURN => Some(p.stillness_s),
            P_MEASURE => Some(p.integration_s()),
            P_NO_PROMPT => Some(p.required_per_stop_s()),
            _ => None,
        };
        match required_each {
            Some(r) => println!(
                "    {name:<72} {d:7.3} s over {n:2}, {mean_ms:7.2} ms each \
                 (required {:6.1} ms, overhead {:+6.2} ms)",
                r * 1e3,
                mean_ms - r * 1e3
            ),
            None => println!("    {name:<72} {d:7.3} s over {n:2}, {mean_ms:7.2} ms each"),
        }
    }
    let responds: Vec<String> = t
        .responds
        .iter()
        .map(|d| format!("{:.2} ms", secs(*d) * 1e3))
        .collect();
    println!("  RespondPrompt round trips: {}", responds.join(", "));
    if !t.delivery_ms.is_empty() {
        let mut d: Vec<f64> = t.delivery_ms.iter().map(|(_, ms)| *ms).collect();
        d.sort_by(f64::total_cmp);
        let at = |q: f64| d[((d.len() - 1) as f64 * q).round() as usize];
        let mut slow: BTreeMap<&str, usize> = BTreeMap::new();
        for (kind, ms) in &t.delivery_ms {
            if *ms > 10.0 {
                *slow.entry(kind).or_default() += 1;
            }
        }
        println!(
            "  WatchRun delivery (event log broadcast -> this client) over {} events: mean \
             {:.2} ms, median {:.2}, p90 {:.2}, max {:.2}; over 10 ms: {:?}",
            d.len(),
            d.iter().sum::<f64>() / d.len() as f64,
            at(0.5),
            at(0.9),
            at(1.0),
            slow
        );
    }
}

/// Driver-level costs on a separate simulated bench: one meter's `READ?` of a stop's samples,
/// and one encoder reading, on the same kind of pty link the daemon's actors use.
fn driver_costs(dir: &Path, p: &Params, reads: usize, angles: usize) -> (f64, f64) {
    let bench = sim_bench(dir, p.time_scale);
    let port = |role| bench.port(role).expect("a sim port");
    let options = Dmm34401aOptions {
        nplc: p.nplc,
        samples: p.samples,
        ..Dmm34401aOptions::default()
    };
    let mut dmm = Dmm34401a::open(
        &port(trical_sim::Role::DmmX),
        Dmm34401a::default_settings(),
        options,
    )
    .expect("open the 34401A");
    dmm.read_volts().expect("READ?");
    let t0 = Instant::now();
    for _ in 0..reads {
        let v = dmm.read_volts().expect("READ?");
        assert_eq!(v.len(), p.samples as usize);
    }
    let read_s = secs(t0.elapsed()) / reads as f64;
    let mut readout = NdReadout::open(
        &port(trical_sim::Role::Readout),
        NdReadout::default_settings(NdStyle::Nd28x),
        NdReadoutOptions::default(),
    )
    .expect("open the readout");
    readout.read_deg().expect("an angle");
    let t0 = Instant::now();
    for _ in 0..angles {
        readout.read_deg().expect("an angle");
    }
    let angle_s = secs(t0.elapsed()) / angles as f64;
    drop(dmm);
    drop(readout);
    if let Ok(bench) = Arc::try_unwrap(bench) {
        bench.shutdown();
    }
    (read_s, angle_s)
}

/// Disk costs in `dir` (the file system of the daemon's journal): one fsync'd line append
/// (`sync_data`), and one atomic replace of a run.json-sized file (write, `sync_all`, rename,
/// directory fsync), as the journal does them.
fn disk_costs(dir: &Path, appends: usize, replaces: usize) -> (f64, f64) {
    use std::io::Write;
    std::fs::create_dir_all(dir).expect("mkdir");
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("events.jsonl"))
        .expect("open");
    let line = format!("{{\"seq\":1,\"kind\":\"{}\"}}\n", "x".repeat(150));
    let t0 = Instant::now();
    for _ in 0..appends {
        file.write_all(line.as_bytes()).expect("write");
        file.sync_data().expect("fsync");
    }
    let append_s = secs(t0.elapsed()) / appends as f64;
    let body = "y".repeat(4096);
    let (path, tmp) = (dir.join("run.json"), dir.join("run.json.tmp"));
    let t0 = Instant::now();
    for _ in 0..replaces {
        let mut f = std::fs::File::create(&tmp).expect("create");
        f.write_all(body.as_bytes()).expect("write");
        f.sync_all().expect("fsync");
        drop(f);
        std::fs::rename(&tmp, &path).expect("rename");
        std::fs::File::open(dir)
            .and_then(|d| d.sync_all())
            .expect("fsync the directory");
    }
    (append_s, secs(t0.elapsed()) / replaces as f64)
}

fn proc_status_kb(pid: &str, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse().ok())
}

/// The real binary over its own `[sim]` bench: wall time and peak RSS of the child.
async fn binary_run(dir: &Path, p: &Params) -> Option<(Timeline, u64, u64)> {
    let exe = env!("CARGO_BIN_EXE_tricald");
    if !Path::new(exe).exists() {
        println!("  {exe} is absent: skipped");
        return None;
    }
    std::fs::write(
        dir.join("child-sim.toml"),
        "[operator]\ndelay_s = 0.0\n[block]\nnoise_v = 2e-6\n",
    )
    .expect("write the sim config");
    let config_path = dir.join("tricald.toml");
    std::fs::write(&config_path, p.config_text("config = \"child-sim.toml\"")).expect("config");
    let mut child = std::process::Command::new(exe)
        .arg("--config")
        .arg(&config_path)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start tricald");
    let pid = child.id().to_string();
    let stderr = child.stderr.take().expect("the child's stderr");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    // Reads the child's stderr to its end: the address, then anything it logs.
    let reader = std::thread::spawn(move || {
        let mut lines = Vec::new();
        for line in std::io::BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            if let Some((_, addr)) = line.split_once(" listening on ") {
                let _ = tx.send(addr.trim().to_string());
            }
            lines.push(line);
        }
        lines
    });
    let addr = tokio::task::spawn_blocking(move || rx.recv_timeout(Duration::from_secs(30)))
        .await
        .expect("join");
    let outcome = match addr {
        Ok(addr) => {
            let (timeline, _) = timed_run(&addr, None, &pid, None, "BENCH-BIN", None).await;
            let hwm = proc_status_kb(&pid, "VmHWM:").unwrap_or(0);
            let rss = proc_status_kb(&pid, "VmRSS:").unwrap_or(0);
            Some((timeline, hwm, rss))
        }
        Err(_) => None,
    };
    // Stops the child (ours, by its pid) as SIGINT/SIGTERM would, then reaps it.
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &pid])
        .status();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if Instant::now() < deadline => {
                tokio::time::sleep(Duration::from_millis(20)).await
            }
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                break;
            }
        }
    }
    let lines = reader.join().unwrap_or_default();
    if outcome.is_none() {
        println!("  tricald did not say where it listens; its stderr:");
        for l in lines {
            println!("    {l}");
        }
    }
    outcome
}

async fn bench(p: Params, watch_rt: &tokio::runtime::Handle) {
    let dir = tempfile::tempdir().expect("a temporary directory");
    println!(
        "parameters: manual stand, settle 0, time_scale {}, NPLC {}, {} samples/stop -> \
         READ? integration {:.1} ms wall per stop (3 meters in parallel, counted once); \
         stillness window {:.1} ms (a real wait of the engine, counted as required); \
         required per run {:.3} s",
        p.time_scale,
        p.nplc,
        p.samples,
        p.integration_s() * 1e3,
        p.stillness_s * 1e3,
        STOPS as f64 * p.required_per_stop_s()
    );

    let (read_s, angle_s) = driver_costs(&dir.path().join("drivers"), &p, 10, 200);
    println!(
        "driver level (separate sim bench): READ? of {} samples {:.2} ms (integration {:.1} ms, \
         +{:.2} ms sim sleeps + serial round trip); one encoder reading {:.3} ms",
        p.samples,
        read_s * 1e3,
        p.integration_s() * 1e3,
        (read_s - p.integration_s()) * 1e3,
        angle_s * 1e3
    );

    let (append_s, replace_s) = disk_costs(&dir.path().join("disk"), 50, 20);
    println!(
        "disk (the journal's file system): fsync'd append {:.2} ms, atomic replace {:.2} ms; \
         on a stop's critical path: its readings row (fsync'd append, the engine waits) and \
         one group commit of events.jsonl (the stop recorded, the next stop, its state and \
         turn prompt: the operator waits) = {:.1} ms; the stop's other events are committed \
         while the meters integrate, and run.json is rewritten only as the run starts and ends",
        append_s * 1e3,
        replace_s * 1e3,
        2.0 * append_s * 1e3
    );

    let sim_dir = dir.path().join("inproc");
    std::fs::create_dir_all(&sim_dir).expect("mkdir");
    let bench = sim_bench(&sim_dir, p.time_scale);
    let config = common::config(&sim_dir, &p.config_text(""));
    let daemon = common::daemon(&config, &bench).await;
    let addr = daemon.addr.to_string();

    let (mean_ms, max_ms) = unary_latency_ms(&addr, 30).await;
    println!(
        "API: a unary RPC (ListRuns) round trip on a warm connection {mean_ms:.2} ms mean, \
         {max_ms:.2} ms max"
    );

    if !p.full {
        let (run, seen) = timed_run(
            &addr,
            Some(&daemon.daemon),
            "self",
            Some(Arc::clone(&bench)),
            "BENCH-Q",
            Some((p.watchers, watch_rt)),
        )
        .await;
        report_run("quick run", &run, &p);
        report_phases(&run, &p);
        assert!(seen.iter().all(|n| *n == run.events), "{seen:?}");
        println!("  {} watchers read all {} events", seen.len(), run.events);
    } else {
        println!("\n== 1. sequencing overhead (this program is the operator, over gRPC) ==");
        let (run1, _) = timed_run(
            &addr,
            Some(&daemon.daemon),
            "self",
            Some(Arc::clone(&bench)),
            "BENCH-1",
            None,
        )
        .await;
        report_run("run 1", &run1, &p);
        report_phases(&run1, &p);

        println!(
            "\n== 2. the same run with {} more WatchRun clients (after_seq 0, every event read) ==",
            p.watchers
        );
        let (run2, seen) = timed_run(
            &addr,
            Some(&daemon.daemon),
            "self",
            Some(Arc::clone(&bench)),
            "BENCH-2",
            Some((p.watchers, watch_rt)),
        )
        .await;
        report_run("run 2", &run2, &p);
        report_phases(&run2, &p);
        let complete = seen.iter().filter(|n| **n == run2.events).count();
        println!(
            "  watchers that read all {} events: {complete} of {} (fewest {:?})",
            run2.events,
            seen.len(),
            seen.iter().min()
        );
        let (run3, _) = timed_run(
            &addr,
            Some(&daemon.daemon),
            "self",
            Some(Arc::clone(&bench)),
            "BENCH-3",
            None,
        )
        .await;
        report_run("run 3 (run 1 again, no watchers)", &run3, &p);
        let (w1, w2, w3) = (secs(run1.wall), secs(run2.wall), secs(run3.wall));
        let required = STOPS as f64 * p.required_per_stop_s();
        let sim_extra = STOPS as f64 * (read_s - p.integration_s()).max(0.0);
        println!(
            "RESULT 1: sequencing overhead ratio (wall / required) run 1 {:.4}, run 3 {:.4} \
             (goal <= 1.05); without the sim's and driver's READ? overhead measured above \
             ({:.2} s per run, an estimate): run 1 {:.4}, run 3 {:.4}",
            w1 / required,
            w3 / required,
            sim_extra,
            (w1 - sim_extra) / required,
            (w3 - sim_extra) / required
        );
        println!(
            "RESULT 2: wall time with {} watchers {:+.2} % vs run 1 (goal < 5 %); {:+.2} % vs the \
             mean of runs 1 and 3; runs 1 and 3 differ by {:.2} %",
            p.watchers,
            (w2 / w1 - 1.0) * 100.0,
            (w2 / ((w1 + w3) / 2.0) - 1.0) * 100.0,
            (w3 / w1 - 1.0).abs() * 100.0
        );
        println!(
            "  CPU time (daemon + sim + clients, all in this process): {:.2} s with {} watchers, \
             {:.2} s and {:.2} s without: {:+.2} s for the watchers",
            run2.cpu_s,
            p.watchers,
            run1.cpu_s,
            run3.cpu_s,
            run2.cpu_s - (run1.cpu_s + run3.cpu_s) / 2.0
        );
        println!(
            "  of which the watchers' client side (decoding, their own runtime): {:.2} s; the \
             daemon's side of {} watchers: {:+.2} s CPU, {:.1} us per event delivered",
            run2.watcher_cpu_s,
            p.watchers,
            run2.cpu_s - run2.watcher_cpu_s - (run1.cpu_s + run3.cpu_s) / 2.0,
            (run2.cpu_s - run2.watcher_cpu_s - (run1.cpu_s + run3.cpu_s) / 2.0) * 1e6
                / (p.watchers * run2.events).max(1) as f64
        );
    }
    daemon.shutdown().await;
    if let Ok(bench) = Arc::try_unwrap(bench) {
        bench.shutdown();
    }

    println!("\n== 3. peak RSS ==");
    let own = proc_status_kb("self", "VmHWM:").unwrap_or(0);
    println!(
        "this process (daemon + sim + {} clients, in-process): VmHWM {:.1} MB (an upper bound)",
        p.watchers + 2,
        own as f64 / 1024.0
    );
    if p.full {
        let child_dir = dir.path().join("binary");
        std::fs::create_dir_all(&child_dir).expect("mkdir");
        if let Some((t, hwm, rss)) = binary_run(&child_dir, &p).await {
            report_run(
                "tricald binary run (its own sim operator turns the head)",
                &t,
                &p,
            );
            report_phases(&t, &p);
            println!(
                "RESULT 3: tricald binary peak RSS (VmHWM after the run) {:.1} MB, VmRSS {:.1} MB \
                 (goal < 50 MB)",
                hwm as f64 / 1024.0,
                rss as f64 / 1024.0
            );
        }
    }
}

fn main() {
    // `cargo bench` passes `--bench`; without it (`cargo test --benches`) one fast run with a
    // few watchers only checks that the machinery works.
    let full = std::env::args().any(|a| a == "--bench");
    let params = if full {
        Params {
            time_scale: 0.1,
            nplc: 10.0,
            samples: 10,
            stillness_s: 0.1,
            watchers: 100,
            full: true,
        }
    } else {
        Params {
            time_scale: 0.0005,
            nplc: 1.0,
            samples: 5,
            stillness_s: 0.02,
            watchers: 3,
            full: false,
        }
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("a tokio runtime");
    let watchers = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name(WATCHER_THREADS)
        .enable_all()
        .build()
        .expect("the watchers' runtime");
    let started = Instant::now();
    runtime.block_on(bench(params, watchers.handle()));
    drop(watchers);
    println!("\n(bench took {:.1} s)", secs(started.elapsed()));
}
