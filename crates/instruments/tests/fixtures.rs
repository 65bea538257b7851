//! The drivers on the byte fixtures from the instruments' manuals
//! (`tests/fixtures/instruments/`, see its README): a scripted peer on a pseudo-terminal sends
//! each transcript's `reply` when it receives its `request`, and the driver's reading (angle,
//! status characters) or its error (kind, and the bytes it shows) is what the transcript says.

mod common;

use common::{fast, Peer, RawPeer, HP_34401A, NO_ERROR};
use serde::Deserialize;
use trical_instruments::{
    AngleReadout, AsciiChamber, AsciiChamberOptions, Chamber, Dmm34401a, Dmm34401aOptions, Error,
    Instrument, InstrumentCode, NdReadout, NdReadoutOptions, NdStyle, RotaryStage, ScanFormat,
    Scanner34970a, Scanner34970aOptions, Smc100, Smc100Options, Voltmeter, WatlowF4, WatlowOptions,
};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Fixtures {
    manual: String,
    style: NdStyle,
    exchange: Vec<Exchange>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Exchange {
    name: String,
    request: String,
    reply: String,
    angle_deg: Option<f64>,
    sorting: Option<String>,
    series: Option<String>,
    error: Option<String>,
    says: Option<String>,
    /// The emulator's set-up (read by the sim's fixture test, not here).
    #[allow(dead_code)]
    emulator: Option<toml::Value>,
}

fn load<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let path = format!(
        "{}/../../tests/fixtures/instruments/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A SCPI instrument's transcripts: the reply to the last of `requests`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScpiFixtures {
    manual: String,
    #[allow(dead_code)]
    instrument: String,
    exchange: Vec<ScpiExchange>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScpiExchange {
    name: String,
    requests: Vec<String>,
    reply: String,
    identity: Option<String>,
    setup_error: Option<i32>,
    volts: Option<Vec<f64>>,
    overload: Option<usize>,
    /// Whether the emulator reproduces it (read by the sim's fixture test).
    #[allow(dead_code)]
    emulated: Option<toml::Value>,
    /// The 34970A's reading format (the driver's default when absent).
    format: Option<ScanFormat>,
    /// The 34970A's scan list.
    channels: Option<Vec<u16>>,
    /// A phrase of the driver's error for a garbled reply.
    garbled: Option<String>,
}

/// The serde name of a status value (`within`, `actual`, ...), as the fixtures spell it.
fn name_of<T: serde::Serialize>(value: &Option<T>) -> Option<String> {
    value.as_ref().map(|v| {
        serde_json::to_value(v)
            .unwrap()
            .as_str()
            .unwrap()
            .to_string()
    })
}

fn run_readout_fixtures(file: &str) {
    let fixtures: Fixtures = load(file);
    assert!(!fixtures.exchange.is_empty(), "{file} has transcripts");
    for exchange in &fixtures.exchange {
        let what = format!("{file}: {} ({})", exchange.name, fixtures.manual);
        let request = exchange.request.clone();
        let reply = exchange.reply.clone().into_bytes();
        let peer = Peer::start(move |message| (message == request).then(|| reply.clone()));
        let mut readout = NdReadout::open(
            &peer.path,
            fast(NdReadout::default_settings(fixtures.style)),
            NdReadoutOptions {
                style: fixtures.style,
                ..Default::default()
            },
        )
        .unwrap();
        let result = readout.read_reading();
        assert_eq!(
            peer.lines(),
            std::slice::from_ref(&exchange.request),
            "{what}: request bytes"
        );
        match (&exchange.angle_deg, &exchange.error) {
            (Some(angle_deg), None) => {
                let reading = result.unwrap_or_else(|e| panic!("{what}: {e}"));
                assert!(
                    (reading.angle_deg - angle_deg).abs() < 1e-9,
                    "{what}: {} deg",
                    reading.angle_deg
                );
                assert_eq!(
                    name_of(&reading.sorting),
                    exchange.sorting,
                    "{what}: sorting"
                );
                assert_eq!(name_of(&reading.series), exchange.series, "{what}: series");
            }
            (None, Some(kind)) => {
                let error = result.expect_err(&what);
                match (kind.as_str(), &error) {
                    ("fault", Error::Fault { .. }) | ("garbled", Error::Garbled { .. }) => {}
                    _ => panic!("{what}: expected a {kind} error, got {error:?}"),
                }
                let text = error.to_string();
                if let Some(says) = &exchange.says {
                    assert!(text.contains(says.as_str()), "{what}: {text}");
                }
                if kind == "garbled" {
                    assert!(
                        text.contains("(hex "),
                        "{what}: the bytes are shown: {text}"
                    );
                }
            }
            _ => panic!("{what}: give angle_deg or error"),
        }
        // The same bytes through the trait every engine uses.
        if exchange.error.is_none() {
            assert!(readout.read_deg().is_ok(), "{what}: read_deg");
        }
    }
}

#[test]
fn nd28x_driver_reads_the_manuals_transcripts() {
    run_readout_fixtures("nd28x.toml");
}

#[test]
fn nd1100_driver_reads_the_manuals_transcripts() {
    run_readout_fixtures("nd1100.toml");
}

/// A SCPI peer that sees the bytes as sent: each message is a line with its terminator kept,
/// so a request is answered only when its bytes, `\n` included, are the transcript's.
fn scpi_peer(mut answer: impl FnMut(&[u8]) -> Option<Vec<u8>> + Send + 'static) -> RawPeer {
    RawPeer::start(
        Box::new(|pending: &mut Vec<u8>| {
            let at = pending.iter().position(|&b| b == b'\n')?;
            Some(pending.drain(..=at).collect())
        }),
        Box::new(move |message: &[u8]| answer(message)),
    )
}

/// The lines a SCPI peer received, terminators trimmed.
fn lines_of(peer: &RawPeer) -> Vec<String> {
    peer.messages()
        .iter()
        .map(|m| String::from_utf8_lossy(m).trim_end().to_string())
        .collect()
}

#[test]
fn dmm34401a_driver_reads_the_manuals_transcripts() {
    let fixtures: ScpiFixtures = load("dmm34401a.toml");
    let mut checked = 0;
    for exchange in &fixtures.exchange {
        let what = format!("dmm34401a.toml: {} ({})", exchange.name, fixtures.manual);
        // Byte for byte, terminators included: a peer that answers only the exact bytes.
        let request = exchange.requests.last().unwrap().clone().into_bytes();
        let reply = exchange.reply.clone();
        let answered = request.clone();
        let peer = scpi_peer(move |message| {
            // The transcript's reply to its request; the rest of a set-up as a meter answers it.
            if message == answered.as_slice() {
                return Some(reply.clone().into_bytes());
            }
            match message {
                b"*IDN?\n" => Some(format!("{HP_34401A}\r\n").into_bytes()),
                b"SYST:ERR?\n" => Some(format!("{NO_ERROR}\r\n").into_bytes()),
                _ => None,
            }
        });
        let samples = exchange.volts.as_ref().map_or(3, |v| v.len() as u32);
        let options = Dmm34401aOptions {
            samples,
            ..Default::default()
        };
        let opened = Dmm34401a::open(&peer.path, fast(Dmm34401a::default_settings()), options);
        if let Some(code) = exchange.setup_error {
            match opened {
                Err(Error::Instrument {
                    code: InstrumentCode::Scpi(c),
                    text,
                    ..
                }) => {
                    assert_eq!(c, code, "{what}");
                    assert_eq!(text, "Undefined header", "{what}");
                }
                other => panic!("{what}: expected instrument error {code}, got {other:?}"),
            }
            assert!(
                peer.messages().contains(&request),
                "{what}: the request's bytes"
            );
            checked += 1;
            continue;
        }
        let mut dmm = opened.unwrap_or_else(|e| panic!("{what}: {e}"));
        if let Some(identity) = &exchange.identity {
            assert_eq!(dmm.identity(), Some(identity.as_str()), "{what}");
        }
        if let Some(volts) = &exchange.volts {
            let got = dmm.read_volts().unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(got.len(), volts.len(), "{what}");
            for (g, v) in got.iter().zip(volts) {
                assert!(
                    (g - v).abs() <= 1e-12 * v.abs().max(1.0),
                    "{what}: {g} vs {v}"
                );
            }
        }
        if let Some(index) = exchange.overload {
            match dmm.read_volts() {
                Err(Error::Overload { index: i, .. }) => assert_eq!(i, index, "{what}"),
                other => panic!("{what}: expected an overload, got {other:?}"),
            }
        }
        // The transcript's request went out exactly, its terminator included.
        assert!(
            peer.messages().contains(&request),
            "{what}: {:?} was not sent byte for byte; sent {:?}",
            String::from_utf8_lossy(&request),
            peer.messages()
                .iter()
                .map(|m| String::from_utf8_lossy(m).to_string())
                .collect::<Vec<_>>()
        );
        checked += 1;
    }
    assert_eq!(checked, fixtures.exchange.len());
}

#[test]
fn scanner34970a_driver_reads_the_manuals_transcripts() {
    let fixtures: ScpiFixtures = load("scanner34970a.toml");
    let mut checked = 0;
    for exchange in &fixtures.exchange {
        let what = format!(
            "scanner34970a.toml: {} ({})",
            exchange.name, fixtures.manual
        );
        let options = Scanner34970aOptions {
            channels: exchange.channels.clone().unwrap_or(vec![101, 102, 103]),
            format: exchange.format.unwrap_or_default(),
            ..Default::default()
        };
        if exchange.volts.is_none() && exchange.overload.is_none() && exchange.garbled.is_none() {
            // A set-up exchange (identity, the format's queries): the driver's own set-up
            // sends the format's commands, checked here against the transcript's.
            let identity = exchange.identity.clone();
            let reply = exchange.reply.clone();
            let peer = scpi_peer(move |message| match message {
                b"*IDN?\n" => Some(reply.clone().into_bytes())
                    .filter(|_| identity.is_some())
                    .or(Some(b"HEWLETT-PACKARD,34970A,0,13-2-2\r\n".to_vec())),
                b"SYST:ERR?\n" => Some(format!("{NO_ERROR}\r\n").into_bytes()),
                _ => None,
            });
            let scanner = Scanner34970a::open(
                &peer.path,
                fast(Scanner34970a::default_settings()),
                options.clone(),
            )
            .unwrap_or_else(|e| panic!("{what}: {e}"));
            if let Some(identity) = &exchange.identity {
                assert_eq!(scanner.identity(), Some(identity.as_str()), "{what}");
            }
            let lines = lines_of(&peer);
            for command in options.format.commands() {
                assert!(lines.contains(&command), "{what}: {command} in {lines:?}");
            }
            // The transcript's set-up commands that the driver sends too (CONF, FORM; its
            // queries and *RST describe the instrument's side) went out byte for byte,
            // terminators included.
            let raw = peer.messages();
            let driver_sends = |r: &&String| {
                (r.starts_with("CONF:") || r.starts_with("FORM:")) && !r.trim_end().ends_with('?')
            };
            for command in exchange.requests.iter().filter(driver_sends) {
                assert!(
                    raw.contains(&command.clone().into_bytes()),
                    "{what}: {command:?} was not sent byte for byte; sent {:?}",
                    raw.iter()
                        .map(|m| String::from_utf8_lossy(m).to_string())
                        .collect::<Vec<_>>()
                );
            }
            let conf = lines.iter().position(|l| l.starts_with("CONF")).unwrap();
            let form = lines.iter().position(|l| l.starts_with("FORM")).unwrap();
            assert!(
                conf < form,
                "{what}: the format after CONF, which resets it"
            );
            checked += 1;
            continue;
        }
        let reply = exchange.reply.clone();
        let request = exchange.requests.last().unwrap().clone().into_bytes();
        let answered = request.clone();
        let peer = scpi_peer(move |message| {
            if message == answered.as_slice() {
                return Some(reply.clone().into_bytes());
            }
            match message {
                b"*IDN?\n" => Some(b"HEWLETT-PACKARD,34970A,0,13-2-2\r\n".to_vec()),
                b"SYST:ERR?\n" => Some(format!("{NO_ERROR}\r\n").into_bytes()),
                _ => None,
            }
        });
        let mut scanner =
            Scanner34970a::open(&peer.path, fast(Scanner34970a::default_settings()), options)
                .unwrap_or_else(|e| panic!("{what}: {e}"));
        let result = scanner.read_volts();
        if let Some(volts) = &exchange.volts {
            let got = result.unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(got.len(), volts.len(), "{what}");
            for (g, v) in got.iter().zip(volts) {
                assert!(
                    (g - v).abs() <= 1e-12 * v.abs().max(1.0),
                    "{what}: {g} vs {v}"
                );
            }
        } else if let Some(index) = exchange.overload {
            match result {
                Err(Error::Overload { index: i, .. }) => assert_eq!(i, index, "{what}"),
                other => panic!("{what}: expected an overload, got {other:?}"),
            }
        } else if let Some(phrase) = &exchange.garbled {
            let error = result.expect_err(&what);
            assert!(matches!(error, Error::Garbled { .. }), "{what}: {error:?}");
            let text = error.to_string();
            assert!(text.contains(phrase.as_str()), "{what}: {text}");
            // The bytes received are shown.
            let shown = exchange.reply.trim_end();
            assert!(text.contains(&shown[..20]), "{what}: {text}");
        }
        assert!(
            peer.messages().contains(&request),
            "{what}: {:?} was not sent byte for byte",
            String::from_utf8_lossy(&request)
        );
        checked += 1;
    }
    assert_eq!(checked, fixtures.exchange.len());
}

/// The SMC100's transcripts.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Smc100Fixtures {
    manual: String,
    address: u8,
    exchange: Vec<Smc100Exchange>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Smc100Exchange {
    name: String,
    request: String,
    reply: String,
    identity: Option<String>,
    state: Option<String>,
    state_code: Option<u8>,
    faults: Option<Vec<String>>,
    error_letter: Option<String>,
    says: Option<String>,
    position_deg: Option<f64>,
    garbled: Option<String>,
    /// The emulator's steps (read by the sim's fixture test).
    #[allow(dead_code)]
    emulator: Option<toml::Value>,
}

#[test]
fn smc100_driver_reads_the_manuals_transcripts() {
    let fixtures: Smc100Fixtures = load("smc100.toml");
    const VERSION: &str = "1VE SMC_CC - Controller-driver version  3. 1. 2\r\n";
    for exchange in &fixtures.exchange {
        let what = format!("smc100.toml: {} ({})", exchange.name, fixtures.manual);
        let request = exchange.request.trim_end_matches('\n').to_string();
        let reply = exchange.reply.clone();
        let address = fixtures.address;
        // The set-up's VE, TE and TS are answered as a ready controller would; every later
        // message that is the transcript's request gets the transcript's reply.
        let mut seen = std::collections::HashMap::<String, usize>::new();
        let peer = RawPeer::start(
            RawPeer::lines_ended_by(b'\n'),
            Box::new(move |message: &[u8]| {
                let line = String::from_utf8_lossy(message).to_string();
                let count = seen.entry(line.clone()).or_default();
                *count += 1;
                let in_setup = (line.ends_with("TE\r") || line.ends_with("TS\r")) && *count == 1;
                if line == request && !in_setup {
                    return Some(reply.clone().into_bytes());
                }
                let ok = |body: &str| Some(format!("{address}{body}\r\n").into_bytes());
                match line.strip_prefix(&address.to_string()).unwrap_or("") {
                    "VE\r" => Some(VERSION.as_bytes().to_vec()),
                    "TE\r" => ok("TE@"),
                    "TS\r" => ok("TS000032"),
                    "TP\r" => ok("TP10"),
                    _ => None,
                }
            }),
        );
        let options = Smc100Options {
            address,
            poll_interval_ms: 2,
            move_timeout_ms: 300,
            ..Default::default()
        };
        let mut stage = Smc100::open(&peer.path, fast(Smc100::default_settings()), options)
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        if let Some(identity) = &exchange.identity {
            assert_eq!(stage.identity(), Some(identity.as_str()), "{what}");
        }
        if let Some(code) = exchange.state_code {
            let status = stage.status().unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(status.state_code, code, "{what}");
            assert_eq!(name_of(&Some(status.state())), exchange.state, "{what}");
            assert_eq!(Some(status.faults()), exchange.faults, "{what}");
        }
        if let Some(position_deg) = exchange.position_deg {
            let got = stage
                .position_deg()
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            assert!((got - position_deg).abs() < 1e-12, "{what}: {got}");
        }
        match exchange.error_letter.as_deref() {
            // The set-up's own TE read it: the controller was opened.
            Some("@") => {}
            Some(letter) => {
                let error = stage.move_to_deg(10.0).expect_err(&what);
                match &error {
                    Error::Instrument {
                        code: InstrumentCode::Letter(l),
                        ..
                    } => assert_eq!(l.to_string(), letter, "{what}"),
                    other => panic!("{what}: expected the controller's refusal, got {other:?}"),
                }
                if let Some(says) = &exchange.says {
                    assert!(error.to_string().contains(says.as_str()), "{what}: {error}");
                }
            }
            None => {}
        }
        if let Some(phrase) = &exchange.garbled {
            let error = stage.status().expect_err(&what);
            assert!(matches!(error, Error::Garbled { .. }), "{what}: {error:?}");
            let text = error.to_string();
            assert!(text.contains(phrase.as_str()), "{what}: {text}");
            assert!(text.contains(exchange.reply.trim_end()), "{what}: {text}");
        }
        // The request went out as the manual writes it: address, command, CR LF.
        let sent: Vec<Vec<u8>> = peer.messages();
        let wanted = exchange.request.as_bytes();
        assert!(
            sent.iter()
                .any(|m| [m.as_slice(), b"\n"].concat() == wanted),
            "{what}: {:?} not among {:?}",
            exchange.request,
            sent.iter()
                .map(|m| String::from_utf8_lossy(m).to_string())
                .collect::<Vec<_>>()
        );
    }
}

/// The Watlow F4's transcripts (hex frames).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WatlowFixtures {
    manual: String,
    exchange: Vec<WatlowExchange>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WatlowExchange {
    name: String,
    action: String,
    options: Option<toml::Table>,
    set_point_c: Option<f64>,
    request: String,
    reply: String,
    celsius: Option<f64>,
    #[serde(default)]
    echo: bool,
    exception: Option<u8>,
    error: Option<String>,
    /// Whether the emulator reproduces it (read by the sim's fixture test).
    #[allow(dead_code)]
    #[serde(default)]
    emulated: bool,
}

/// `"01 03 00 64"` as bytes.
fn hex(text: &str) -> Vec<u8> {
    text.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap_or_else(|_| panic!("{b:?} is not hex")))
        .collect()
}

#[test]
fn watlow_f4_driver_reads_the_manuals_transcripts() {
    let fixtures: WatlowFixtures = load("watlow_f4.toml");
    // The set-up's read of the process value, answered 25.0 C.
    let setup_read = hex("01 03 00 64 00 01 C5 D5");
    let setup_reply = hex("01 03 02 00 FA 38 07");
    let mut checked = 0;
    for exchange in &fixtures.exchange {
        let what = format!("watlow_f4.toml: {} ({})", exchange.name, fixtures.manual);
        if exchange.action == "none" {
            continue;
        }
        let request = hex(&exchange.request);
        let reply = hex(&exchange.reply);
        let (setup_read, setup_reply) = (setup_read.clone(), setup_reply.clone());
        let mut reads = 0;
        let peer = RawPeer::start(
            RawPeer::fixed(8),
            Box::new(move |message: &[u8]| {
                if message == setup_read.as_slice() {
                    reads += 1;
                    if reads == 1 {
                        return Some(setup_reply.clone());
                    }
                }
                (message == request.as_slice()).then(|| reply.clone())
            }),
        );
        let mut options = toml::Table::try_from(WatlowOptions {
            timeout_ms: 100,
            ..Default::default()
        })
        .unwrap();
        options.extend(exchange.options.clone().unwrap_or_default());
        let options: WatlowOptions = options.try_into().unwrap_or_else(|e| panic!("{what}: {e}"));
        let mut chamber = WatlowF4::open(&peer.path, fast(WatlowF4::default_settings()), options)
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        peer.clear();
        let result: Result<Option<f64>, Error> = match exchange.action.as_str() {
            "read-pv" => chamber.read_temperature_c().map(Some),
            "set-point" => chamber
                .set_point_c(exchange.set_point_c.expect("set_point_c"))
                .map(|_| None),
            other => panic!("{what}: action {other}"),
        };
        // The request went out byte for byte.
        assert_eq!(
            peer.messages(),
            [hex(&exchange.request)],
            "{what}: request bytes"
        );
        if let Some(celsius) = exchange.celsius {
            let got = result.unwrap_or_else(|e| panic!("{what}: {e}")).unwrap();
            assert!((got - celsius).abs() < 1e-9, "{what}: {got} C");
        } else if exchange.echo {
            result.unwrap_or_else(|e| panic!("{what}: {e}"));
        } else if let Some(code) = exchange.exception {
            match result {
                Err(Error::ModbusException { code: c, .. }) => assert_eq!(c, code, "{what}"),
                other => panic!("{what}: expected exception {code}, got {other:?}"),
            }
        } else if exchange.error.as_deref() == Some("crc") {
            match result {
                Err(Error::Crc { .. }) => {}
                other => panic!("{what}: expected a CRC error, got {other:?}"),
            }
        } else {
            panic!("{what}: no outcome");
        }
        checked += 1;
    }
    assert!(checked >= 7, "{checked} transcripts checked");
}

/// The ASCII chambers' templates and transcripts.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AsciiFixtures {
    chamber: Vec<AsciiModel>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AsciiModel {
    name: String,
    manual: String,
    options: AsciiChamberOptions,
    setup_reply: String,
    exchange: Vec<AsciiExchange>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AsciiExchange {
    name: String,
    action: String,
    set_point_c: Option<f64>,
    request: String,
    reply: Option<String>,
    celsius: Option<f64>,
    #[serde(default)]
    ok: bool,
    garbled: Option<String>,
}

#[test]
fn ascii_chamber_templates_read_the_manuals_transcripts() {
    let fixtures: AsciiFixtures = load("ascii_chamber.toml");
    let mut checked = 0;
    for model in &fixtures.chamber {
        for exchange in &model.exchange {
            let what = format!(
                "ascii_chamber.toml: {}: {} ({})",
                model.name, exchange.name, model.manual
            );
            let terminator = model.options.line.write_terminator.clone();
            let last = *terminator.as_bytes().last().expect("a write terminator");
            let request = exchange.request.clone();
            let reply = exchange.reply.clone();
            let setup_read = format!("{}{terminator}", model.options.read_command);
            let setup_reply = model.setup_reply.clone();
            let mut answered_setup = false;
            let peer = RawPeer::start(
                RawPeer::lines_ended_by(last),
                Box::new(move |message: &[u8]| {
                    let mut line = message.to_vec();
                    line.push(last);
                    if line == setup_read.as_bytes() && !answered_setup {
                        answered_setup = true;
                        return Some(setup_reply.clone().into_bytes());
                    }
                    if line == request.as_bytes() {
                        return reply.clone().map(String::into_bytes);
                    }
                    None
                }),
            );
            let mut settings = fast(AsciiChamber::default_settings());
            settings.timeout_ms = 150;
            let mut chamber = AsciiChamber::open(&peer.path, settings, model.options.clone())
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            peer.clear();
            let result = match exchange.action.as_str() {
                "read" => chamber.read_temperature_c().map(Some),
                "read-set-point" => chamber.read_set_point_c().map(Some),
                "set-point" => chamber
                    .set_point_c(exchange.set_point_c.expect("set_point_c"))
                    .map(|_| None),
                other => panic!("{what}: action {other}"),
            };
            if exchange.reply.is_none() {
                // Nothing answers a bare command: wait until the peer has it.
                let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
                while peer.messages().is_empty() && std::time::Instant::now() < deadline {
                    std::thread::sleep(std::time::Duration::from_millis(2));
                }
            }
            let sent: Vec<Vec<u8>> = peer
                .messages()
                .into_iter()
                .map(|mut m| {
                    m.push(last);
                    m
                })
                .collect();
            assert_eq!(
                sent,
                [exchange.request.as_bytes().to_vec()],
                "{what}: request bytes"
            );
            if let Some(celsius) = exchange.celsius {
                let got = result.unwrap_or_else(|e| panic!("{what}: {e}")).unwrap();
                assert!((got - celsius).abs() < 1e-9, "{what}: {got}");
            } else if exchange.ok {
                result.unwrap_or_else(|e| panic!("{what}: {e}"));
            } else if let Some(phrase) = &exchange.garbled {
                let error = result.expect_err(&what);
                assert!(matches!(error, Error::Garbled { .. }), "{what}: {error:?}");
                let text = error.to_string();
                assert!(text.contains(phrase.as_str()), "{what}: {text}");
                let shown = exchange.reply.as_deref().unwrap().trim_end();
                assert!(text.contains(shown), "{what}: the bytes in {text}");
            } else {
                panic!("{what}: no outcome");
            }
            checked += 1;
        }
    }
    assert!(checked >= 12, "{checked} transcripts");
}
