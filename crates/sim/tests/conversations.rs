//! The emulated 34465A and the emulated Prologix adapter with its 3458A meters answer the
//! byte conversations of their manuals (`tests/fixtures/instruments/dmm34465a.toml`,
//! `dmm3458a.toml`) as the real instruments do: each step's bytes sent over the emulator's own
//! link (the 34465A's LAN socket, the adapter's pty), each reply compared with the
//! conversation's, byte for byte but for the digits and signs of values (and the serial number
//! and firmware of `*IDN?`).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde::Deserialize;
use trical_sim::{Role, SimBench, SimConfig, Voltmeters};

#[derive(Debug, Deserialize)]
struct Conversations {
    manual: String,
    conversation: Vec<Conversation>,
}

#[derive(Debug, Deserialize)]
struct Conversation {
    name: String,
    steps: Vec<Step>,
    emulated: Option<String>,
}

#[derive(Debug, Deserialize)]
struct Step {
    send: String,
    reply: Option<String>,
    reply_hex: Option<String>,
}

fn load(name: &str) -> Conversations {
    let path = format!(
        "{}/../../tests/fixtures/instruments/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// Digits and signs of values replaced, so two replies of the same shape compare equal.
fn shape(bytes: &[u8]) -> Vec<u8> {
    bytes
        .iter()
        .map(|b| match b {
            b'0'..=b'9' => b'#',
            b'+' | b'-' | b' ' => b'~',
            other => *other,
        })
        .collect()
}

/// Reads `n` bytes (or up to a LF when `n` is `None`) within 5 s.
fn read_reply(link: &mut dyn Read, n: Option<usize>) -> Vec<u8> {
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut out = Vec::new();
    let mut byte = [0u8; 1];
    while Instant::now() < deadline {
        match link.read(&mut byte) {
            Ok(1) => {
                out.push(byte[0]);
                let done = match n {
                    Some(n) => out.len() >= n,
                    None => byte[0] == b'\n',
                };
                if done {
                    return out;
                }
            }
            _ => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    panic!(
        "no complete reply within 5 s: {:?}",
        String::from_utf8_lossy(&out)
    );
}

fn play(link: &mut (impl Read + Write), fixtures: &Conversations) {
    for conversation in &fixtures.conversation {
        assert_eq!(conversation.emulated.as_deref(), Some("shape"));
        let what = format!("{} ({})", conversation.name, fixtures.manual);
        for step in &conversation.steps {
            link.write_all(step.send.as_bytes()).unwrap();
            if let Some(text) = &step.reply {
                let got = read_reply(link, None);
                if step.send == "*IDN?\n" {
                    let got = String::from_utf8_lossy(&got);
                    assert!(
                        got.starts_with("Keysight Technologies,3446") && got.ends_with('\n'),
                        "{what}: {got}"
                    );
                } else {
                    assert_eq!(
                        String::from_utf8_lossy(&shape(&got)),
                        String::from_utf8_lossy(&shape(text.as_bytes())),
                        "{what}: the reply to {:?}",
                        step.send
                    );
                }
            }
            if let Some(hex) = &step.reply_hex {
                let expected: Vec<u8> = (0..hex.len())
                    .step_by(2)
                    .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                    .collect();
                let got = read_reply(link, Some(expected.len()));
                if expected.starts_with(b"#") {
                    // A definite-length block: the header and the final LF exactly.
                    let header = 2 + usize::from(expected[1] - b'0');
                    assert_eq!(got[..header], expected[..header], "{what}: block header");
                    assert_eq!(got.last(), Some(&b'\n'), "{what}: LF after the block");
                } else {
                    let value = f64::from_be_bytes(got[..8].try_into().unwrap());
                    assert!(
                        value.is_finite() && value.abs() < 20.0,
                        "{what}: DREAL {value}"
                    );
                }
            }
        }
    }
}

#[test]
fn the_34465a_emulator_answers_the_manuals_conversation() {
    let mut config = SimConfig::for_tests(0.001);
    config.instruments.voltmeters = Voltmeters::Three34465a;
    let bench = SimBench::start(config).unwrap();
    let socket = bench.lan_ports(Role::DmmX).unwrap().socket;
    let mut stream = TcpStream::connect(socket).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    play(&mut stream, &load("dmm34465a.toml"));
}

#[test]
fn the_prologix_and_3458a_emulators_answer_the_manuals_conversation() {
    let mut config = SimConfig::for_tests(0.001);
    config.instruments.voltmeters = Voltmeters::Three3458a;
    let bench = SimBench::start(config).unwrap();
    let path = bench.port(Role::GpibAdapter).unwrap();
    let mut port = serialport::new(&path, 115_200)
        .timeout(Duration::from_millis(20))
        .open_native()
        .unwrap();
    play(&mut port, &load("dmm3458a.toml"));
}
