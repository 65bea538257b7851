//! The browser console as served by `tricald` (issue 27): the page open in headless Chromium
//! while the daemon is killed (SIGKILL) and restarted mid-run shows every event exactly once;
//! requests from another origin are refused without CORS; the page and its files carry their
//! content types and a Content-Security-Policy that allows nothing from outside; with TLS
//! configured the console is served over TLS only.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::os::unix::process::ExitStatusExt;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::process::{all_events, daemon_toml, free_port, operate, DaemonProcess, SIM_BENCH_TOML};
use tokio::time::timeout;
use trical_proto::v1 as pb;

/// Stops recorded before the daemon is killed (at least).
const KILL_AFTER_STOPS: u32 = 20;

/// The daemon's config with the console on the fixed `web_port` (the page reconnects to the
/// same origin after the restart).
fn with_console(web_port: u16) -> impl Fn(u16) -> String {
    move |port| {
        format!(
            "{}\n[web]\nlisten = \"127.0.0.1:{web_port}\"\n",
            daemon_toml(port)
        )
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_open_page_reconnects_after_a_kill_and_shows_every_event_exactly_once() {
    timeout(Duration::from_secs(240), kill_and_restart_under_the_page())
        .await
        .expect("the scenario ends within 240 s");
}

async fn kill_and_restart_under_the_page() {
    trical_testkit::browser::require_browser_tools();
    let dir = tempfile::tempdir().unwrap();
    let web_port = free_port();
    let url = format!("http://127.0.0.1:{web_port}/");
    let mut daemon_a = DaemonProcess::start(
        dir.path(),
        "daemon-a",
        with_console(web_port),
        SIM_BENCH_TOML,
        None,
    );
    let mut api = timeout(Duration::from_secs(25), daemon_a.connect())
        .await
        .expect("daemon A answers");
    let run = api
        .start_run(pb::StartRunRequest {
            unit_serial: "SN-CONSOLE-KILL".into(),
            operator: "test".into(),
            plan: "standard".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let run_id = run.id.clone();

    // The page: opened while the run waits at its first mounting prompt.
    let ready = dir.path().join("page-ready");
    let page = {
        let (url, run_id, ready) = (url.clone(), run_id.clone(), ready.clone());
        tokio::task::spawn_blocking(move || {
            trical_testkit::browser::run_script(
                "reconnect.mjs",
                &[
                    ("CONSOLE_URL", url.as_str()),
                    ("RUN_ID", run_id.as_str()),
                    ("READY_FILE", ready.to_str().unwrap()),
                ],
            )
        })
    };
    let deadline = Instant::now() + Duration::from_secs(60);
    while !ready.exists() {
        assert!(
            !page.is_finished(),
            "the page script ended before showing the run"
        );
        assert!(
            Instant::now() < deadline,
            "the page shows no event within 60 s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // Daemon A: the run goes on (the test answers the mounting prompts), killed after 20 stops.
    let seen_a = Arc::new(Mutex::new(Vec::new()));
    let operator_a = tokio::spawn(operate(api.clone(), run_id.clone(), 0, Arc::clone(&seen_a)));
    timeout(Duration::from_secs(30), async {
        loop {
            let run = common::get_run(&mut api, run_id.clone()).await;
            assert!(run.stops_done < 54, "the run ended before the kill");
            if run.stops_done >= KILL_AFTER_STOPS {
                return;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await
    .expect("20 stops within 30 s");
    let killed_ms = trical_testkit::browser::epoch_ms();
    let status = daemon_a.kill();
    assert_eq!(status.signal(), Some(9), "daemon A was killed by SIGKILL");
    let _ = timeout(Duration::from_secs(5), operator_a).await;
    let last_seen_a = seen_a.lock().unwrap().last().map_or(0, |e| e.seq);
    // Down long enough for the page to notice and retry a few times.
    tokio::time::sleep(Duration::from_millis(1500)).await;

    // Daemon B on the same data directory and ports: resume, answer the remount, complete.
    let mut daemon_b = DaemonProcess::start(
        dir.path(),
        "daemon-b",
        with_console(web_port),
        SIM_BENCH_TOML,
        None,
    );
    let mut api = timeout(Duration::from_secs(25), daemon_b.connect())
        .await
        .expect("daemon B answers");
    let restarted_ms = trical_testkit::browser::epoch_ms();
    let seen_b = Arc::new(Mutex::new(Vec::new()));
    let operator_b = tokio::spawn(operate(
        api.clone(),
        run_id.clone(),
        last_seen_a,
        Arc::clone(&seen_b),
    ));
    api.resume_run(pb::ResumeRunRequest {
        run_id: run_id.clone(),
    })
    .await
    .unwrap();
    timeout(Duration::from_secs(60), operator_b)
        .await
        .unwrap_or_else(|_| {
            panic!(
                "the resumed run does not end; log:\n{}",
                daemon_b.log_text()
            )
        })
        .unwrap()
        .unwrap();

    let shown = page.await.unwrap();
    let journal: Vec<u64> = all_events(&mut api, &run_id)
        .await
        .iter()
        .map(|e| e.seq)
        .collect();
    let shown_seqs: Vec<u64> = shown["seqs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_u64().unwrap())
        .collect();
    assert!(
        journal.len() > 250,
        "a standard run journals about 311 events: {}",
        journal.len()
    );
    assert_eq!(
        shown_seqs,
        journal,
        "the page shows each journalled event once, in order (page {} events, journal {})",
        shown_seqs.len(),
        journal.len()
    );
    assert_eq!(shown["stops"], "54 / 54", "{shown}");
    let states: Vec<&str> = shown["connectionStates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    eprintln!(
        "the page showed {} events (killed after seq {last_seen_a}); connection: {states:?}",
        shown_seqs.len()
    );
    let reconnecting = states.iter().position(|s| *s == "reconnecting");
    assert!(
        reconnecting.is_some_and(|i| states[i + 1..].contains(&"live")),
        "the page says it reconnects, then is live again: {states:?}"
    );
    // While the daemon is down Chromium logs each refused retry, and at the kill itself the
    // streams the kill cut (the run's event stream: Chromium says
    // ERR_INCOMPLETE_CHUNKED_ENCODING, at most one per open stream). Nothing else may appear:
    // a refused connection only between the kill and the restart (a retry sent just before
    // daemon B listened may be logged up to a second after it answers), a cut stream only
    // within a second of the kill.
    let mut cut_streams = 0;
    for problem in shown["problems"].as_array().unwrap() {
        let text = problem.as_str().unwrap();
        let at_ms: u64 = text
            .strip_prefix("[t=")
            .and_then(|rest| rest.split(']').next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("a problem without its time: {text}"));
        if text.contains("net::ERR_INCOMPLETE_CHUNKED_ENCODING") {
            cut_streams += 1;
            assert!(
                (killed_ms..=killed_ms + 1000).contains(&at_ms),
                "a cut stream {} ms after the kill: {text}",
                at_ms as i64 - killed_ms as i64
            );
            continue;
        }
        assert!(
            text.contains("net::ERR_CONNECTION_REFUSED"),
            "an unexpected console problem: {text}"
        );
        assert!(
            (killed_ms..=restarted_ms + 1000).contains(&at_ms),
            "a refused connection outside the outage ({killed_ms}..{restarted_ms} ms): {text}"
        );
    }
    assert!(cut_streams <= 2, "{cut_streams} streams cut by one kill");
}

/// Sends `request` to `addr` and reads what comes back until the peer closes (5 s at most).
fn exchange(addr: &str, request: &str) -> Vec<u8> {
    let mut stream = TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    stream.write_all(request.as_bytes()).unwrap();
    let mut raw = Vec::new();
    let _ = stream.read_to_end(&mut raw);
    raw
}

/// One HTTP/1.1 request to the console; the status line and the headers, lower-cased names.
fn http(addr: &str, request: &str) -> (u16, Vec<(String, String)>, Vec<u8>) {
    let raw = exchange(addr, request);
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("an HTTP response");
    let head = String::from_utf8_lossy(&raw[..split]).to_string();
    let mut lines = head.lines();
    let status: u16 = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    (status, headers, raw[split + 4..].to_vec())
}

fn header<'a>(headers: &'a [(String, String)], name: &str) -> Option<&'a str> {
    headers
        .iter()
        .find(|(k, _)| k == name)
        .map(|(_, v)| v.as_str())
}

/// A gRPC-Web `GetBench` call over HTTP/1.1 (an empty message in one data frame).
fn grpc_web_get_bench(host: &str, origin: Option<&str>) -> String {
    let origin = origin.map_or(String::new(), |o| format!("Origin: {o}\r\n"));
    format!(
        "POST /trical.v1.Bench/GetBench HTTP/1.1\r\nHost: {host}\r\n{origin}\
         Content-Type: application/grpc-web+proto\r\nX-Grpc-Web: 1\r\nContent-Length: 5\r\n\
         Connection: close\r\n\r\n\0\0\0\0\0"
    )
}

/// The daemon of `config` in this process, its console on a free loopback port.
fn start_with_console(
    config: &tricald::config::Config,
) -> (tokio::runtime::Runtime, tricald::api::server::RunningDaemon) {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let daemon = runtime
        .block_on(tricald::api::server::start(
            config,
            tricald::api::server::StartOptions {
                listen: Some("127.0.0.1:0".parse().unwrap()),
                web_listen: Some("127.0.0.1:0".parse().unwrap()),
                ..Default::default()
            },
        ))
        .unwrap();
    (runtime, daemon)
}

#[test]
fn the_console_answers_its_own_origin_only_and_serves_nothing_from_outside() {
    let dir = tempfile::tempdir().unwrap();
    let config_path = dir.path().join("tricald.toml");
    std::fs::write(dir.path().join("sim-bench.toml"), SIM_BENCH_TOML).unwrap();
    std::fs::write(&config_path, daemon_toml(free_port())).unwrap();
    let config = tricald::config::Config::load(&config_path).unwrap();
    let (runtime, daemon) = start_with_console(&config);
    let url = daemon.web_url.clone().expect("the console is served");
    let host = url
        .trim_start_matches("http://")
        .trim_end_matches('/')
        .to_string();

    // The page and its files, with their types and the policy.
    for (path, content_type) in [
        ("/", "text/html; charset=utf-8"),
        ("/console.js", "text/javascript; charset=utf-8"),
        ("/console.css", "text/css; charset=utf-8"),
    ] {
        let (status, headers, body) = http(
            &host,
            &format!("GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"),
        );
        assert_eq!(status, 200, "GET {path}");
        assert_eq!(
            header(&headers, "content-type"),
            Some(content_type),
            "GET {path}"
        );
        assert_eq!(
            header(&headers, "content-security-policy"),
            Some(tricald::api::web::CONTENT_SECURITY_POLICY),
            "GET {path}"
        );
        let asset = trical_console::asset(path.trim_start_matches('/')).unwrap();
        assert_eq!(body, asset.bytes, "GET {path} serves the embedded file");
    }
    let policy = tricald::api::web::CONTENT_SECURITY_POLICY;
    assert!(policy.contains("default-src 'none'") && policy.contains("connect-src 'self'"));
    assert!(
        !policy.contains('*') && !policy.contains("http"),
        "{policy}"
    );
    let (status, _, _) = http(
        &host,
        &format!("GET /nothing.js HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"),
    );
    assert_eq!(status, 404);

    // gRPC-Web from the page's own origin (and from no page at all) is answered.
    for origin in [Some(url.trim_end_matches('/')), None] {
        let (status, headers, body) = http(&host, &grpc_web_get_bench(&host, origin));
        assert_eq!(status, 200, "GetBench from {origin:?}");
        assert!(
            header(&headers, "content-type").is_some_and(|t| t.starts_with("application/grpc-web")),
            "{headers:?}"
        );
        assert!(
            String::from_utf8_lossy(&body).contains("grpc-status:0"),
            "GetBench answered OK: {:?}",
            String::from_utf8_lossy(&body)
        );
        assert_eq!(header(&headers, "access-control-allow-origin"), None);
    }

    // Another site's page: the call and its CORS preflight refused, and no CORS header given.
    for origin in ["http://evil.example", "http://127.0.0.1:1", "null"] {
        let (status, headers, _) = http(&host, &grpc_web_get_bench(&host, Some(origin)));
        assert_eq!(status, 403, "a call from {origin}");
        assert_eq!(header(&headers, "access-control-allow-origin"), None);
        let (status, headers, _) = http(
            &host,
            &format!(
                "OPTIONS /trical.v1.Bench/StartRun HTTP/1.1\r\nHost: {host}\r\nOrigin: {origin}\r\n\
                 Access-Control-Request-Method: POST\r\n\
                 Access-Control-Request-Headers: content-type,x-grpc-web\r\nConnection: close\r\n\r\n"
            ),
        );
        assert_eq!(status, 403, "a preflight from {origin}");
        assert_eq!(header(&headers, "access-control-allow-origin"), None);
    }
    runtime.block_on(daemon.shutdown());
}

#[test]
fn with_tls_configured_the_console_is_served_over_tls_only() {
    trical_testkit::browser::require_browser_tools();
    let dir = tempfile::tempdir().unwrap();
    let certified = rcgen::generate_simple_self_signed(vec!["127.0.0.1".to_string()]).unwrap();
    std::fs::write(dir.path().join("cert.pem"), certified.cert.pem()).unwrap();
    std::fs::write(
        dir.path().join("key.pem"),
        certified.key_pair.serialize_pem(),
    )
    .unwrap();
    std::fs::write(dir.path().join("sim-bench.toml"), SIM_BENCH_TOML).unwrap();
    let config_path = dir.path().join("tricald.toml");
    std::fs::write(
        &config_path,
        daemon_toml(free_port()).replacen(
            "[server]\n",
            "[server]\ntls_cert = \"cert.pem\"\ntls_key = \"key.pem\"\n\
             tokens = [{ role = \"viewer\", token = \"tls-view-1\" }]\n",
            1,
        ),
    )
    .unwrap();
    let config = tricald::config::Config::load(&config_path).unwrap();
    let (runtime, daemon) = start_with_console(&config);
    let url = daemon.web_url.clone().expect("the console is served");
    assert!(url.starts_with("https://"), "{url}");
    let shown = trical_testkit::browser::run_script(
        "tls.mjs",
        &[("CONSOLE_URL", url.as_str()), ("TOKEN", "tls-view-1")],
    );
    assert_eq!(shown["role"], "viewer", "{shown}");
    assert!(shown["instruments"].as_u64().unwrap() >= 4, "{shown}");
    let protocols = shown["protocols"].as_array().unwrap();
    assert!(
        protocols.iter().all(|p| p == "h2"),
        "the page and its calls over HTTP/2 on TLS: {protocols:?}"
    );
    // The certificate is the test's own: that is the only thing the browser was told to forgive.
    assert!(shown["problems"].as_array().unwrap().is_empty(), "{shown}");
    // Plain HTTP to the console's port gets no page.
    let host = url.trim_start_matches("https://").trim_end_matches('/');
    let raw = exchange(
        host,
        &format!("GET / HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"),
    );
    assert!(
        !String::from_utf8_lossy(&raw).contains("<!doctype html>"),
        "plain HTTP must not serve the page"
    );
    runtime.block_on(daemon.shutdown());
}
