//! The drivers on the byte fixtures from the instruments' manuals
//! (`tests/fixtures/instruments/`, see its README): a scripted peer on a pseudo-terminal sends
//! each transcript's `reply` when it receives its `request`, and the driver's reading (angle,
//! status characters) or its error (kind, and the bytes it shows) is what the transcript says.

mod common;

use common::{fast, Peer};
use serde::Deserialize;
use trical_instruments::{AngleReadout, Error, NdReadout, NdReadoutOptions, NdStyle};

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

fn load(name: &str) -> Fixtures {
    let path = format!(
        "{}/../../tests/fixtures/instruments/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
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
    let fixtures = load(file);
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
