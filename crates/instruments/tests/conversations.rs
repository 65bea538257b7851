//! The LAN and GPIB drivers on the byte conversations of their manuals
//! (`tests/fixtures/instruments/dmm34465a.toml`, `dmm3458a.toml`): a scripted peer (a TCP
//! socket for the Truevolt, a pseudo-terminal standing for the Prologix adapter's serial port
//! for the 3458A) takes every byte the driver sends, checks it against the conversation step
//! by step, answers where the conversation answers, and the driver's readings are the
//! conversation's.

use std::io::{Read, Write};
use std::net::TcpListener;
use std::time::Duration;

use serde::Deserialize;
use trical_instruments::serialport::{SerialPort, TTYPort};
use trical_instruments::{
    Dmm34465a, Dmm34465aOptions, Dmm3458a, Dmm3458aOptions, PortSettings, Voltmeter,
};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Conversations {
    manual: String,
    instrument: String,
    conversation: Vec<Conversation>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Conversation {
    name: String,
    options: toml::Table,
    address: Option<u8>,
    steps: Vec<Step>,
    volts: Vec<f64>,
    #[allow(dead_code)]
    emulated: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Step {
    send: String,
    reply: Option<String>,
    reply_hex: Option<String>,
}

impl Step {
    fn reply_bytes(&self) -> Vec<u8> {
        match (&self.reply, &self.reply_hex) {
            (Some(text), None) => text.as_bytes().to_vec(),
            (None, Some(hex)) => (0..hex.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                .collect(),
            (None, None) => Vec::new(),
            _ => panic!("a step has reply or reply_hex, not both"),
        }
    }
}

fn load(name: &str) -> Conversations {
    let path = format!(
        "{}/../../tests/fixtures/instruments/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// Plays `steps` on `peer`: reads exactly each step's bytes (within 5 s), checks them, writes the
/// reply. Returns the first mismatch, if any.
fn play(
    peer: &mut dyn Read,
    out: &mut dyn Write,
    steps: &[Step],
    what: &str,
) -> Result<(), String> {
    for (i, step) in steps.iter().enumerate() {
        let mut got = vec![0u8; step.send.len()];
        let mut filled = 0;
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while filled < got.len() {
            match peer.read(&mut got[filled..]) {
                Ok(0) => return Err(format!("{what}: step {i}: the driver closed the link")),
                Ok(n) => filled += n,
                Err(_) if std::time::Instant::now() < deadline => {}
                Err(e) => {
                    return Err(format!(
                        "{what}: step {i}: waiting for {:?}: {e}",
                        step.send
                    ))
                }
            }
        }
        if got != step.send.as_bytes() {
            return Err(format!(
                "{what}: step {i}: the driver sent {:?}, the manual's conversation {:?}",
                String::from_utf8_lossy(&got),
                step.send
            ));
        }
        let reply = step.reply_bytes();
        if !reply.is_empty() {
            out.write_all(&reply).map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

fn fast(settings: PortSettings) -> PortSettings {
    PortSettings {
        timeout_ms: 1000,
        ..settings
    }
}

#[test]
fn the_truevolt_driver_speaks_the_manuals_conversation() {
    let fixtures = load("dmm34465a.toml");
    assert_eq!(fixtures.instrument, "dmm-34465a");
    for conversation in fixtures.conversation {
        let what = format!("{} ({})", conversation.name, fixtures.manual);
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let steps = conversation.steps.clone();
        let peer_what = what.clone();
        let peer = std::thread::spawn(move || {
            let (stream, _) = listener.accept().unwrap();
            stream
                .set_read_timeout(Some(Duration::from_millis(50)))
                .unwrap();
            let mut reader = stream.try_clone().unwrap();
            let mut writer = stream;
            play(&mut reader, &mut writer, &steps, &peer_what)
        });
        let options: Dmm34465aOptions = toml::Value::Table(conversation.options.clone())
            .try_into()
            .unwrap();
        let resource = format!("TCPIP::127.0.0.1::{port}::SOCKET");
        let outcome = Dmm34465a::open(&resource, fast(Dmm34465a::default_settings()), options)
            .and_then(|mut dmm| dmm.read_volts());
        peer.join().unwrap().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(outcome.unwrap(), conversation.volts, "{what}");
    }
}

#[test]
fn the_3458a_driver_and_the_prologix_link_speak_the_manuals_conversation() {
    let fixtures = load("dmm3458a.toml");
    assert_eq!(fixtures.instrument, "dmm-3458a");
    for conversation in fixtures.conversation {
        let what = format!("{} ({})", conversation.name, fixtures.manual);
        let (mut master, slave) = TTYPort::pair().unwrap();
        master.set_timeout(Duration::from_millis(50)).unwrap();
        let path = slave.name().unwrap();
        let steps = conversation.steps.clone();
        let peer_what = what.clone();
        let peer = std::thread::spawn(move || {
            let mut writer = master.try_clone_native().unwrap();
            let outcome = play(&mut master, &mut writer, &steps, &peer_what);
            // The pty stays open until the driver has read the last reply.
            (outcome, master, writer, slave)
        });
        let options: Dmm3458aOptions = toml::Value::Table(conversation.options.clone())
            .try_into()
            .unwrap();
        let settings = PortSettings {
            gpib_adapter: Some(format!("prologix:{path}")),
            ..fast(Dmm3458a::default_settings())
        };
        let resource = format!("GPIB::{}::INSTR", conversation.address.unwrap());
        let outcome =
            Dmm3458a::open(&resource, settings, options).and_then(|mut dmm| dmm.read_volts());
        let (played, _master, _writer, _slave) = peer.join().unwrap();
        played.unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(outcome.unwrap(), conversation.volts, "{what}");
    }
}

/// A USBTMC meter that is not plugged in: an open error naming the resource and what USB
/// devices there are (none on a CI machine), never a panic.
#[test]
fn a_usbtmc_meter_that_is_absent_is_an_open_error_naming_it() {
    let resource = "USB0::0x2A8D::0x0101::MY57500123::0::INSTR";
    let error = Dmm34465a::open(
        resource,
        Dmm34465a::default_settings(),
        Dmm34465aOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(error, trical_instruments::Error::Open { .. }),
        "{error:?}"
    );
    let text = error.to_string();
    assert!(
        text.contains("USB::0x2A8D::0x0101::MY57500123::INSTR"),
        "{text}"
    );
}
