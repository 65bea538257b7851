//! The chamber drivers over real pseudo-terminals against scripted peers: a Watlow F4 that
//! can misbehave on request (wrong slave, wrong function, short frame, bad CRC, exception,
//! silence), and an ASCII chamber with CR-ended lines.

mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{fast, plain, RawPeer};
use trical_instruments::modbus_rtu::with_crc;
use trical_instruments::*;

/// How the scripted F4 answers the next request.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Misbehave {
    None,
    WrongSlave,
    WrongFunction,
    UnknownFunction,
    Short,
    BadCrc,
    Silent,
    Exception(u8),
}

#[derive(Debug)]
struct F4 {
    registers: Vec<(u16, u16)>,
    next: Misbehave,
}

impl F4 {
    fn new() -> Self {
        F4 {
            // 23.5 C air, 20.1 C input 2, set point 25.0 C.
            registers: vec![(100, 235), (104, 201), (300, 250)],
            next: Misbehave::None,
        }
    }

    fn register(&self, address: u16) -> Option<u16> {
        self.registers
            .iter()
            .find(|(a, _)| *a == address)
            .map(|(_, v)| *v)
    }

    fn answer(&mut self, request: &[u8]) -> Option<Vec<u8>> {
        let misbehave = std::mem::replace(&mut self.next, Misbehave::None);
        let (slave, function) = (request[0], request[1]);
        let address = u16::from_be_bytes([request[2], request[3]]);
        let word = u16::from_be_bytes([request[4], request[5]]);
        let exception = |code: u8| with_crc(&[slave, function | 0x80, code]);
        let mut reply = match (misbehave, function) {
            (Misbehave::Silent, _) => return None,
            (Misbehave::Exception(code), _) => exception(code),
            (_, 0x03) => match self.register(address) {
                Some(value) => {
                    let [hi, lo] = value.to_be_bytes();
                    with_crc(&[slave, 0x03, 0x02, hi, lo])
                }
                None => exception(2),
            },
            (_, 0x06) => match self.registers.iter_mut().find(|(a, _)| *a == address) {
                Some(entry) => {
                    entry.1 = word;
                    request.to_vec()
                }
                None => exception(2),
            },
            _ => exception(1),
        };
        match misbehave {
            Misbehave::WrongSlave => {
                reply[0] = slave.wrapping_add(1);
                reply = with_crc(&reply[..reply.len() - 2]);
            }
            Misbehave::WrongFunction => {
                reply[1] = 0x04;
                reply = with_crc(&reply[..reply.len() - 2]);
            }
            Misbehave::UnknownFunction => reply = with_crc(&[slave, 0x42, 0x01, 0x02, 0x03]),
            Misbehave::Short => reply.truncate(4),
            Misbehave::BadCrc => {
                let last = reply.len() - 1;
                reply[last] ^= 0x5A;
            }
            _ => {}
        }
        Some(reply)
    }
}

fn f4_peer() -> (RawPeer, Arc<Mutex<F4>>) {
    let f4 = Arc::new(Mutex::new(F4::new()));
    let state = Arc::clone(&f4);
    let peer = RawPeer::start(
        RawPeer::fixed(8),
        Box::new(move |request| state.lock().unwrap().answer(request)),
    );
    (peer, f4)
}

fn watlow_options() -> WatlowOptions {
    WatlowOptions {
        timeout_ms: 100,
        ..WatlowOptions::default()
    }
}

fn open_watlow(peer: &RawPeer, options: WatlowOptions) -> Result<WatlowF4> {
    WatlowF4::open(&peer.path, fast(WatlowF4::default_settings()), options)
}

#[test]
fn watlow_requests_are_byte_exact_and_values_scaled() {
    let (peer, _f4) = f4_peer();
    let mut chamber = open_watlow(
        &peer,
        WatlowOptions {
            input2_register: Some(104),
            ..watlow_options()
        },
    )
    .unwrap();
    // The set-up's read of register 100 (0x64): 01 03 00 64 00 01, CRC C5 D5.
    assert_eq!(
        peer.messages(),
        [vec![0x01, 0x03, 0x00, 0x64, 0x00, 0x01, 0xC5, 0xD5]]
    );
    assert_eq!(chamber.identity(), None);
    assert!((chamber.read_temperature_c().unwrap() - 23.5).abs() < 1e-12);
    assert!((chamber.read_set_point_c().unwrap() - 25.0).abs() < 1e-12);
    assert_eq!(chamber.read_input2_c().unwrap(), Some(20.1));
    peer.clear();
    chamber.set_point_c(-12.54).unwrap();
    let write = &peer.messages()[0];
    // -12.5 C = -125 counts = 0xFF83 to register 300 (0x012C).
    assert_eq!(write[..6], [0x01, 0x06, 0x01, 0x2C, 0xFF, 0x83]);
    assert_eq!(*write, with_crc(&write[..6]));
    assert!((chamber.read_set_point_c().unwrap() + 12.5).abs() < 1e-12);
}

#[test]
fn watlow_refuses_bad_set_points_before_sending() {
    let (peer, _f4) = f4_peer();
    let mut chamber = open_watlow(&peer, watlow_options()).unwrap();
    peer.clear();
    for bad in [f64::NAN, f64::INFINITY, 180.5, -70.1, 1e9] {
        let error = chamber.set_point_c(bad).unwrap_err();
        assert!(matches!(error, Error::Config { .. }), "{bad}: {error}");
    }
    std::thread::sleep(Duration::from_millis(20));
    assert!(peer.messages().is_empty(), "{:?}", peer.messages());
    drop(chamber);
    let narrow = WatlowOptions {
        set_point_min_c: 10.0,
        set_point_max_c: 60.0,
        ..watlow_options()
    };
    let mut chamber = open_watlow(&peer, narrow).unwrap();
    assert!(chamber.set_point_c(5.0).is_err());
    chamber.set_point_c(60.0).unwrap();
}

#[test]
fn watlow_faults_are_typed_and_the_next_request_recovers() {
    let (peer, f4) = f4_peer();
    let mut chamber = open_watlow(&peer, watlow_options()).unwrap();
    let inject = |m: Misbehave| f4.lock().unwrap().next = m;

    inject(Misbehave::WrongSlave);
    let error = chamber.read_temperature_c().unwrap_err();
    assert!(
        matches!(
            error,
            Error::WrongEcho {
                field: EchoField::Slave,
                expected: 1,
                received: 2,
                ..
            }
        ),
        "{error}"
    );
    assert!(error.is_retryable());

    inject(Misbehave::WrongFunction);
    let error = chamber.read_temperature_c().unwrap_err();
    assert!(
        matches!(
            error,
            Error::WrongEcho {
                field: EchoField::Function,
                expected: 3,
                received: 4,
                ..
            }
        ),
        "{error}"
    );

    inject(Misbehave::UnknownFunction);
    let error = chamber.read_temperature_c().unwrap_err();
    assert!(
        matches!(
            error,
            Error::WrongEcho {
                field: EchoField::Function,
                received: 0x42,
                ..
            }
        ),
        "{error}"
    );

    inject(Misbehave::Short);
    let error = chamber.read_temperature_c().unwrap_err();
    assert!(
        matches!(
            &error,
            Error::ShortFrame {
                expected_len: 7,
                received_len: 4,
                reply,
                ..
            } if reply == "01 03 02 00"
        ),
        "{error}"
    );

    inject(Misbehave::BadCrc);
    let error = chamber.read_temperature_c().unwrap_err();
    assert!(matches!(error, Error::Crc { .. }), "{error}");
    assert!(error.to_string().contains("CRC mismatch"), "{error}");

    inject(Misbehave::Exception(4));
    let error = chamber.set_point_c(30.0).unwrap_err();
    assert!(
        matches!(
            error,
            Error::ModbusException {
                code: 4,
                register: 300,
                function: 6,
                ..
            }
        ),
        "{error}"
    );
    assert!(
        error
            .to_string()
            .ends_with("server device failure (4) from Modbus slave 1, register 300 (function 06)"),
        "{error}"
    );

    inject(Misbehave::Silent);
    let started = Instant::now();
    let error = chamber.read_temperature_c().unwrap_err();
    assert!(
        matches!(
            error,
            Error::Timeout {
                timeout_ms: 100,
                ..
            }
        ),
        "{error}"
    );
    trical_testkit::assert_gave_up_after(
        started.elapsed(),
        Duration::from_millis(100),
        "a silent chamber",
    );

    assert!((chamber.read_temperature_c().unwrap() - 23.5).abs() < 1e-12);
}

#[test]
fn watlow_unknown_register_is_an_exception_naming_it() {
    let (peer, _f4) = f4_peer();
    let mut chamber = open_watlow(
        &peer,
        WatlowOptions {
            input2_register: Some(108),
            ..watlow_options()
        },
    )
    .unwrap();
    let error = chamber.read_input2_c().unwrap_err();
    assert_eq!(
        error.to_string(),
        format!(
            "{}: illegal data address (2) from Modbus slave 1, register 108 (function 03)",
            peer.path
        )
    );
    assert!(!error.is_retryable());
}

#[test]
fn watlow_open_fails_on_a_silent_port_and_reconnect_reruns_setup() {
    let silent = RawPeer::start(RawPeer::fixed(8), Box::new(|_| None));
    let error = open_watlow(&silent, watlow_options()).unwrap_err();
    assert!(matches!(error, Error::Timeout { .. }), "{error}");

    let (peer, _f4) = f4_peer();
    let mut chamber = open_watlow(&peer, watlow_options()).unwrap();
    peer.clear();
    chamber.reconnect().unwrap();
    assert_eq!(peer.messages().len(), 1);
    assert_eq!(peer.messages()[0][..4], [0x01, 0x03, 0x00, 0x64]);

    let bad = WatlowOptions {
        address: 0,
        ..watlow_options()
    };
    assert!(matches!(open_watlow(&peer, bad), Err(Error::Config { .. })));
}

#[test]
fn chamber_kinds_open_by_name() {
    let (peer, _f4) = f4_peer();
    let kind: InstrumentKind = "chamber-watlow-f4".parse().unwrap();
    let mut instrument = kind
        .open(&peer.path, fast(kind.default_settings()))
        .unwrap();
    assert!(matches!(instrument, AnyInstrument::Chamber(_)));
    assert_eq!(instrument.read().unwrap(), [23.5]);
}

// ---------------------------------------------------------------- ASCII chamber

/// A chamber answering `PV?`, `SP?` and `SP <value>` (CR-ended), optionally with `OK`.
fn ascii_peer(acknowledge: bool) -> RawPeer {
    let set_point = Arc::new(Mutex::new(String::from("25.0")));
    RawPeer::start(
        RawPeer::lines_ended_by(b'\r'),
        Box::new(move |line| {
            let text = String::from_utf8_lossy(line).into_owned();
            match text.as_str() {
                "PV?" => Some(b"23.4\r\n".to_vec()),
                "SP?" => Some(format!("{}\r", set_point.lock().unwrap()).into_bytes()),
                "JUNK?" => Some(b"E#!\r".to_vec()),
                _ => match text.strip_prefix("SP ") {
                    Some(value) => {
                        *set_point.lock().unwrap() = value.to_owned();
                        acknowledge.then(|| b"OK\r".to_vec())
                    }
                    None => acknowledge.then(|| b"ERR\r".to_vec()),
                },
            }
        }),
    )
}

#[test]
fn ascii_chamber_reads_and_sets_with_the_default_templates() {
    let peer = ascii_peer(false);
    let mut chamber = AsciiChamber::open(
        &peer.path,
        fast(AsciiChamber::default_settings()),
        AsciiChamberOptions::default(),
    )
    .unwrap();
    assert_eq!(chamber.read_temperature_c().unwrap(), 23.4);
    chamber.set_point_c(-20.04).unwrap();
    assert_eq!(chamber.read_set_point_c().unwrap(), -20.0);
    let messages: Vec<String> = peer
        .messages()
        .iter()
        .map(|m| String::from_utf8_lossy(m).into_owned())
        .collect();
    assert_eq!(messages, ["PV?", "PV?", "SP -20.0", "SP?"]);
    let error = chamber.set_point_c(f64::NAN).unwrap_err();
    assert!(matches!(error, Error::Config { .. }), "{error}");
    assert_eq!(
        peer.messages().len(),
        4,
        "nothing sent for a refused set point"
    );
}

#[test]
fn ascii_chamber_checks_acknowledgements_and_patterns() {
    let peer = ascii_peer(true);
    let options = AsciiChamberOptions {
        set_point_command: "SP {value:.2}".into(),
        set_point_reply: Some("OK".into()),
        ..AsciiChamberOptions::default()
    };
    let mut chamber =
        AsciiChamber::open(&peer.path, fast(AsciiChamber::default_settings()), options).unwrap();
    chamber.set_point_c(40.0).unwrap();
    assert_eq!(chamber.read_set_point_c().unwrap(), 40.0);
    assert_eq!(String::from_utf8_lossy(&peer.messages()[1]), "SP 40.00");
    drop(chamber);

    let options = AsciiChamberOptions {
        read_command: "JUNK?".into(),
        ..AsciiChamberOptions::default()
    };
    let error = AsciiChamber::open(&peer.path, fast(plain()), options).unwrap_err();
    assert!(
        matches!(&error, Error::Garbled { reply, .. } if reply == "\"E#!\" (hex 45 23 21)"),
        "{error}"
    );

    let options = AsciiChamberOptions {
        set_point_command: "SP".into(),
        ..AsciiChamberOptions::default()
    };
    assert!(matches!(
        AsciiChamber::open(&peer.path, plain(), options),
        Err(Error::Config { .. })
    ));
}

#[test]
fn chamber_drivers_are_send() {
    fn assert_send<T: Send>() {}
    assert_send::<WatlowF4>();
    assert_send::<AsciiChamber>();
    assert_send::<Box<dyn Chamber>>();
}
