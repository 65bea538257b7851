//! The emulators reproduce the byte fixtures from the instruments' manuals
//! (`tests/fixtures/instruments/`, see its README) byte for byte: for each transcript with an
//! `[exchange.emulator]` set-up, the simulated bench is configured so, the shaft turned to the
//! angle, the request sent over the emulator's pty, and the bytes read back are the reply.

mod common;

use std::time::Duration;

use common::Client;
use serde::Deserialize;
use trical_sim::{Fault, ReadoutKind, Role, SimBench, SimConfig};

#[derive(Debug, Deserialize)]
struct Fixtures {
    manual: String,
    style: String,
    exchange: Vec<Exchange>,
}

#[derive(Debug, Deserialize)]
struct Exchange {
    name: String,
    request: String,
    reply: String,
    emulator: Option<Emulator>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Emulator {
    angle_deg: f64,
    #[serde(default)]
    fault: bool,
    sorting: Option<String>,
    series: Option<String>,
    label: Option<String>,
    #[serde(default)]
    crlf: bool,
}

fn load<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let path = format!(
        "{}/../../tests/fixtures/instruments/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn reproduce(file: &str) {
    let fixtures: Fixtures = load(file);
    let mut reproduced = 0;
    for exchange in &fixtures.exchange {
        let Some(emulator) = &exchange.emulator else {
            continue;
        };
        let what = format!("{file}: {} ({})", exchange.name, fixtures.manual);
        let mut config = SimConfig::for_tests(0.001);
        let i = &mut config.instruments;
        i.readout = match fixtures.style.as_str() {
            "nd28x" => ReadoutKind::Nd28x,
            "nd1100" => ReadoutKind::Nd1100,
            other => panic!("{file}: style {other}"),
        };
        i.readout_sorting = emulator.sorting.clone().unwrap_or_else(|| " ".into());
        i.readout_series = emulator.series.clone().unwrap_or_else(|| " ".into());
        if let Some(label) = &emulator.label {
            i.readout_label = label.clone();
        }
        i.readout_line_end = if emulator.crlf { "crlf" } else { "cr" }.to_string();
        let bench = SimBench::start(config).unwrap_or_else(|e| panic!("{what}: {e}"));
        bench.turn_head_to(emulator.angle_deg).unwrap();
        if emulator.fault {
            bench.inject(Fault::EncoderError { active: true }).unwrap();
        }
        let mut port = Client::open(&bench.port(Role::Readout).unwrap());
        port.send(exchange.request.as_bytes());
        let got = port.read_bytes(exchange.reply.len(), Duration::from_secs(2));
        assert_eq!(
            String::from_utf8_lossy(&got),
            exchange.reply,
            "{what}: the emulator's bytes"
        );
        port.expect_silence(Duration::from_millis(50));
        reproduced += 1;
    }
    assert!(
        reproduced >= 3,
        "{file}: {reproduced} transcripts reproduced"
    );
}

#[test]
fn the_nd28x_emulator_sends_the_manuals_bytes() {
    reproduce("nd28x.toml");
}

#[test]
fn the_nd1100_emulator_sends_the_manuals_bytes() {
    reproduce("nd1100.toml");
}

#[derive(Debug, Deserialize)]
struct ScpiFixtures {
    manual: String,
    exchange: Vec<ScpiExchange>,
}

#[derive(Debug, Deserialize)]
struct ScpiExchange {
    name: String,
    requests: Vec<String>,
    reply: String,
    #[serde(default)]
    emulated: bool,
}

#[test]
fn the_34401a_emulator_sends_the_manuals_bytes() {
    let fixtures: ScpiFixtures = load("dmm34401a.toml");
    let bench = SimBench::start(SimConfig::for_tests(0.001)).unwrap();
    let mut port = Client::open(&bench.port(Role::DmmX).unwrap());
    // Over RS-232 the meter takes remote commands once in remote ("SYSTem:REMote", the
    // manual's RS-232 notes).
    common::remote(&mut port);
    let mut reproduced = 0;
    for exchange in fixtures.exchange.iter().filter(|e| e.emulated) {
        let what = format!("dmm34401a.toml: {} ({})", exchange.name, fixtures.manual);
        let (last, before) = exchange.requests.split_last().unwrap();
        for request in before {
            port.send(request.as_bytes());
        }
        port.expect_silence(Duration::from_millis(50));
        port.send(last.as_bytes());
        let got = port.read_line(Duration::from_secs(2)).expect(&what);
        assert_eq!(String::from_utf8_lossy(&got), exchange.reply, "{what}");
        reproduced += 1;
    }
    assert!(reproduced >= 3, "{reproduced} transcripts reproduced");
}
