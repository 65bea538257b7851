//! Transport and driver tests over real pseudo-terminals: a scripted peer thread on the
//! master end (see `common`), the driver on the slave's path.

mod common;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{fast, plain, scpi, Peer, HP_34401A, NO_ERROR};
use trical_instruments::*;

const DMM_SETUP: [&str; 9] = [
    "SYST:REM",
    "*CLS",
    "*IDN?",
    "CONF:VOLT:DC 10,0.00001",
    "VOLT:DC:NPLC 10",
    "ZERO:AUTO ON",
    "TRIG:SOUR IMM",
    "SAMP:COUN 1",
    "SYST:ERR?",
];

fn dmm_settings() -> PortSettings {
    fast(Dmm34401a::default_settings())
}

fn open_dmm(peer: &Peer) -> Result<Dmm34401a> {
    Dmm34401a::open(&peer.path, dmm_settings(), Dmm34401aOptions::default())
}

// ---------------------------------------------------------------- transport

#[test]
fn transport_frames_lines_and_accepts_both_line_ends() {
    let peer = Peer::start(|line| match line {
        "TWO" => Some(b"first\r\nsecond\n".to_vec()),
        "ONE" => Some(b"only\n".to_vec()),
        _ => None,
    });
    let mut transport = Transport::open(&peer.path, plain(), LineFraming::newline()).unwrap();
    assert_eq!(transport.query("TWO").unwrap(), b"first");
    assert_eq!(transport.read_line("TWO").unwrap(), b"second");
    assert_eq!(transport.query("ONE").unwrap(), b"only");
    assert_eq!(peer.lines(), ["TWO", "ONE"]);
}

#[test]
fn transport_reassembles_fragmented_replies() {
    let peer = Peer::start_with(Box::new(|_| Some(b"+1.23456789E+00\r\n".to_vec())), true);
    let mut transport = Transport::open(&peer.path, plain(), LineFraming::crlf()).unwrap();
    assert_eq!(transport.query("READ?").unwrap(), b"+1.23456789E+00");
}

#[test]
fn transport_uses_a_multi_byte_read_terminator() {
    let peer = Peer::start_with(Box::new(|_| Some(b"a\nb\r\n".to_vec())), true);
    let framing = LineFraming {
        write_terminator: "\r\n".into(),
        read_terminator: "\r\n".into(),
    };
    let mut transport = Transport::open(&peer.path, plain(), framing).unwrap();
    assert_eq!(transport.query("Q").unwrap(), b"a\nb");
}

#[test]
fn transport_times_out_on_silence() {
    let peer = Peer::start(|_| None);
    let settings = PortSettings {
        timeout_ms: 100,
        ..plain()
    };
    let mut transport = Transport::open(&peer.path, settings, LineFraming::newline()).unwrap();
    let started = Instant::now();
    let error = transport.query("*IDN?").unwrap_err();
    let elapsed = started.elapsed();
    assert!(
        matches!(&error, Error::Timeout { command, timeout_ms: 100, .. } if command == "*IDN?"),
        "{error:?}"
    );
    trical_testkit::assert_gave_up_after(elapsed, Duration::from_millis(100), "*IDN? unanswered");
    assert!(
        error.to_string().starts_with(&format!("{}: ", peer.path)),
        "{error}"
    );
}

#[test]
fn transport_reports_a_partial_line_as_garbled() {
    let peer = Peer::start(|_| Some(b"+1.0\x00\xff".to_vec()));
    let settings = PortSettings {
        timeout_ms: 100,
        ..plain()
    };
    let mut transport = Transport::open(&peer.path, settings, LineFraming::newline()).unwrap();
    match transport.query("READ?").unwrap_err() {
        Error::Garbled { reply, reason, .. } => {
            assert_eq!(reply, "\"+1.0\\x00\\xFF\" (hex 2B 31 2E 30 00 FF)");
            assert!(reason.contains("no line terminator"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn transport_rejects_endless_lines() {
    let peer = Peer::start(|_| Some(vec![b'x'; MAX_LINE_BYTES + 100]));
    let mut transport = Transport::open(&peer.path, plain(), LineFraming::newline()).unwrap();
    let error = transport.query("Q").unwrap_err();
    assert!(
        matches!(&error, Error::Garbled { reason, .. } if reason.contains("without a line terminator")),
        "{error:?}"
    );
}

#[test]
fn opens_are_exclusive() {
    let peer = Peer::start(|_| None);
    let first = Transport::open(&peer.path, plain(), LineFraming::newline()).unwrap();
    let error = Transport::open(&peer.path, plain(), LineFraming::newline()).unwrap_err();
    assert!(
        matches!(&error, Error::Open { port, .. } if *port == peer.path),
        "{error:?}"
    );
    assert!(error.to_string().contains("busy"), "{error}");
    drop(first);
    Transport::open(&peer.path, plain(), LineFraming::newline()).unwrap();
}

#[test]
fn opening_a_missing_port_names_it() {
    let error = Dmm34401a::open(
        "/dev/does-not-exist",
        dmm_settings(),
        Dmm34401aOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(&error, Error::Open { .. }), "{error:?}");
    assert!(error.is_link_lost());
    let message = error.to_string();
    assert!(
        message.starts_with("/dev/does-not-exist: cannot open"),
        "{message}"
    );
}

#[test]
fn every_flow_control_opens_on_a_pty_without_blocking() {
    for flow in [
        FlowControl::None,
        FlowControl::RtsCts,
        FlowControl::DtrDsr,
        FlowControl::XonXoff,
    ] {
        let peer = Peer::start(|_| Some(b"pong\r\n".to_vec()));
        // A DSR wait would show: it is 5 s here.
        let settings = PortSettings {
            dsr_wait_ms: 5000,
            ..fast(PortSettings::new(19200, Framing::SEVEN_EVEN_TWO, flow))
        };
        let mut transport = Transport::open(&peer.path, settings, LineFraming::newline()).unwrap();
        let started = Instant::now();
        assert_eq!(transport.query("ping").unwrap(), b"pong", "{flow}");
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "{flow}: {:?}",
            started.elapsed()
        );
    }
}

#[test]
fn a_vanished_port_is_a_disconnection() {
    let peer = Peer::start(scpi(HP_34401A, NO_ERROR, "+1.0E+00"));
    // The port by a link that goes with the device, as udev's /dev/serial/by-id names a USB
    // adapter: a pty's own /dev/pts number is free once closed, and another test's (or
    // process's) new pty may take it at once, so that path would not stay gone.
    let link = std::env::temp_dir().join(format!("trical-vanishing-{}", std::process::id()));
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&peer.path, &link).unwrap();
    let path = link.to_str().unwrap().to_string();
    let mut dmm = Dmm34401a::open(&path, dmm_settings(), Dmm34401aOptions::default()).unwrap();
    peer.hang_up();
    std::fs::remove_file(&link).unwrap();
    let error = dmm.read_volts().unwrap_err();
    assert!(
        matches!(&error, Error::Disconnected { port, .. } if *port == path),
        "{error:?}"
    );
    assert!(error.is_link_lost());
    // The port stays closed; a reconnect cannot reopen a path that is gone.
    assert!(
        matches!(dmm.read_volts().unwrap_err(), Error::Disconnected { reason, .. } if reason.contains("closed"))
    );
    assert!(dmm.reconnect().unwrap_err().is_link_lost());
}

// ---------------------------------------------------------------- 34401A

#[test]
fn dmm_setup_is_sent_in_order_and_identity_kept() {
    let peer = Peer::start(scpi(HP_34401A, NO_ERROR, "+1.23456789E+00"));
    let mut dmm = open_dmm(&peer).unwrap();
    assert_eq!(peer.lines(), DMM_SETUP);
    assert_eq!(dmm.identity(), Some(HP_34401A));
    assert_eq!(dmm.identity_fields().unwrap().model, "34401A");
    assert_eq!(dmm.port(), peer.path);
    assert_eq!(dmm.read_volts().unwrap(), [1.23456789]);
    assert_eq!(peer.lines().last().unwrap(), "READ?");
}

#[test]
fn dmm_options_shape_the_setup_and_multi_sample_readings() {
    let peer = Peer::start(scpi(
        HP_34401A,
        NO_ERROR,
        "+1.00000000E+00,-2.50000000E-01,+3.0E-06",
    ));
    let options = Dmm34401aOptions {
        range_v: 1.0,
        resolution_v: 1e-6,
        nplc: 100.0,
        auto_zero: AutoZero::Once,
        samples: 3,
        ..Default::default()
    };
    let mut dmm = Dmm34401a::open(&peer.path, dmm_settings(), options).unwrap();
    assert_eq!(
        peer.lines()[3..8],
        [
            "CONF:VOLT:DC 1,0.000001",
            "VOLT:DC:NPLC 100",
            "ZERO:AUTO ONCE",
            "TRIG:SOUR IMM",
            "SAMP:COUN 3"
        ]
    );
    assert_eq!(dmm.read_volts().unwrap(), [1.0, -0.25, 3e-6]);
}

#[test]
fn dmm_wrong_identity_is_refused() {
    let peer = Peer::start(scpi("Agilent Technologies,34410A,MY1,2.35", NO_ERROR, ""));
    let error = open_dmm(&peer).unwrap_err();
    match &error {
        Error::WrongIdentity {
            expected,
            got,
            port,
        } => {
            assert_eq!(expected, "34401A");
            assert_eq!(got, "Agilent Technologies,34410A,MY1,2.35");
            assert_eq!(port, &peer.path);
        }
        other => panic!("{other:?}"),
    }
    // Nothing is configured on a wrong instrument.
    assert_eq!(peer.lines(), ["SYST:REM", "*CLS", "*IDN?"]);
}

#[test]
fn dmm_error_queue_entry_is_a_typed_error() {
    let peer = Peer::start(scpi(HP_34401A, "-113,\"Undefined header\"", ""));
    let error = open_dmm(&peer).unwrap_err();
    match &error {
        Error::Instrument { code, text, .. } => {
            assert_eq!(*code, InstrumentCode::Scpi(-113));
            assert_eq!(text, "Undefined header");
        }
        other => panic!("{other:?}"),
    }
    let message = error.to_string();
    assert!(
        message.starts_with(&peer.path)
            && message.contains("-113")
            && message.contains("Undefined header"),
        "{message}"
    );
}

#[test]
fn dmm_overload_is_never_a_number() {
    for reading in ["+9.90000000E+37", "-9.90000000E+37"] {
        let peer = Peer::start(scpi(HP_34401A, NO_ERROR, reading));
        let mut dmm = open_dmm(&peer).unwrap();
        let error = dmm.read_volts().unwrap_err();
        assert!(
            matches!(
                error,
                Error::Overload {
                    index: 0,
                    channel: None,
                    ..
                }
            ),
            "{error:?}"
        );
    }
}

#[test]
fn dmm_timeout_names_port_and_command() {
    let mut base = scpi(HP_34401A, NO_ERROR, "");
    let peer = Peer::start(move |line| if line == "READ?" { None } else { base(line) });
    let options = Dmm34401aOptions {
        read_timeout_ms: Some(100),
        ..Default::default()
    };
    let mut dmm = Dmm34401a::open(&peer.path, dmm_settings(), options).unwrap();
    let started = Instant::now();
    let error = dmm.read_volts().unwrap_err();
    trical_testkit::assert_gave_up_after(
        started.elapsed(),
        Duration::from_millis(100),
        "the 34401A's READ? unanswered",
    );
    assert!(
        matches!(&error, Error::Timeout { command, .. } if command == "READ?"),
        "{error:?}"
    );
    let message = error.to_string();
    assert!(
        message.contains(&peer.path) && message.contains("READ?") && message.contains("100 ms"),
        "{message}"
    );
    assert!(error.is_retryable());
}

#[test]
fn dmm_timeout_during_setup() {
    let peer = Peer::start(|line| (line == "*IDN?").then(|| format!("{HP_34401A}\n").into_bytes()));
    let error = open_dmm(&peer).unwrap_err();
    assert!(
        matches!(&error, Error::Timeout { command, .. } if command == "SYST:ERR?"),
        "{error:?}"
    );
}

#[test]
fn dmm_garbage_is_garbled_and_the_next_read_recovers() {
    let reads = Arc::new(AtomicUsize::new(0));
    let counter = reads.clone();
    let mut base = scpi(HP_34401A, NO_ERROR, "");
    let peer = Peer::start(move |line| {
        if line == "READ?" {
            return Some(if counter.fetch_add(1, Ordering::SeqCst) == 0 {
                b"\x13\xfe#garbage!\r\n".to_vec()
            } else {
                b"-1.50000000E+00\r\n".to_vec()
            });
        }
        base(line)
    });
    let mut dmm = open_dmm(&peer).unwrap();
    match dmm.read_volts().unwrap_err() {
        Error::Garbled {
            reply,
            command,
            port,
            ..
        } => {
            assert_eq!(
                reply,
                "\"\\x13\\xFE#garbage!\" (hex 13 FE 23 67 61 72 62 61 67 65 21)"
            );
            assert_eq!(command, "READ?");
            assert_eq!(port, peer.path);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(dmm.read_volts().unwrap(), [-1.5]);
}

#[test]
fn dmm_reconnect_resends_the_setup() {
    let peer = Peer::start(scpi(HP_34401A, NO_ERROR, "+2.0E+00"));
    let mut dmm = open_dmm(&peer).unwrap();
    peer.clear();
    dmm.reconnect().unwrap();
    assert_eq!(peer.lines(), DMM_SETUP);
    assert_eq!(dmm.identity(), Some(HP_34401A));
    assert_eq!(dmm.read_volts().unwrap(), [2.0]);
}

#[test]
fn dmm_rejects_bad_options_before_opening() {
    let options = Dmm34401aOptions {
        samples: 0,
        ..Default::default()
    };
    let error = Dmm34401a::open("/dev/does-not-exist", dmm_settings(), options).unwrap_err();
    assert!(matches!(error, Error::Config { .. }), "{error:?}");
}

// ---------------------------------------------------------------- 34970A

#[test]
fn scanner_setup_and_reading_in_channel_order() {
    let peer = Peer::start(scpi(
        "HEWLETT-PACKARD,34970A,0,13-2-2",
        NO_ERROR,
        "+1.0E+00,101,+2.0E+00,102,-3.0E+00,103",
    ));
    let mut scanner = Scanner34970a::open(
        &peer.path,
        fast(Scanner34970a::default_settings()),
        Scanner34970aOptions::default(),
    )
    .unwrap();
    assert_eq!(
        peer.lines(),
        [
            "SYST:REM",
            "*CLS",
            "*IDN?",
            "CONF:VOLT:DC 10,0.00001,(@101:103)",
            "ROUT:SCAN (@101:103)",
            "FORM:READ:CHAN ON",
            "FORM:READ:UNIT OFF",
            "FORM:READ:TIME OFF",
            "FORM:READ:ALAR OFF",
            "SYST:ERR?"
        ]
    );
    assert_eq!(scanner.identity(), Some("HEWLETT-PACKARD,34970A,0,13-2-2"));
    assert_eq!(scanner.read_volts().unwrap(), [1.0, 2.0, -3.0]);
}

#[test]
fn scanner_accepts_34972a_and_scattered_channels() {
    let peer = Peer::start(scpi(
        "Agilent Technologies,34972A,MY1,1.0",
        NO_ERROR,
        "+1.0,201,+2.0,205,+3.0,203",
    ));
    let options = Scanner34970aOptions {
        channels: vec![201, 205, 203],
        ..Default::default()
    };
    let mut scanner =
        Scanner34970a::open(&peer.path, fast(Scanner34970a::default_settings()), options).unwrap();
    assert_eq!(
        peer.lines()[3..5],
        [
            "CONF:VOLT:DC 10,0.00001,(@201,205,203)",
            "ROUT:SCAN (@201,205,203)"
        ]
    );
    assert_eq!(scanner.channels(), [201, 205, 203]);
    assert_eq!(scanner.read_volts().unwrap().len(), 3);
}

#[test]
fn scanner_refuses_a_voltmeter() {
    let peer = Peer::start(scpi(HP_34401A, NO_ERROR, ""));
    let error = Scanner34970a::open(
        &peer.path,
        fast(Scanner34970a::default_settings()),
        Scanner34970aOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(&error, Error::WrongIdentity { expected, .. } if expected == "34970A or 34972A"),
        "{error:?}"
    );
}

#[test]
fn scanner_overload_names_the_channel_and_short_replies_are_garbled() {
    let peer = Peer::start(scpi(
        "Agilent,34970A,0,1",
        NO_ERROR,
        "+1.0E+00,101,+9.90000000E+37,102,+1.0E+00,103",
    ));
    let mut scanner = Scanner34970a::open(
        &peer.path,
        fast(Scanner34970a::default_settings()),
        Scanner34970aOptions::default(),
    )
    .unwrap();
    let error = scanner.read_volts().unwrap_err();
    assert!(
        matches!(
            error,
            Error::Overload {
                index: 1,
                channel: Some(102),
                ..
            }
        ),
        "{error:?}"
    );
    assert!(error.to_string().contains("channel 102"), "{error}");

    let peer = Peer::start(scpi(
        "Agilent,34970A,0,1",
        NO_ERROR,
        "+1.0E+00,101,+2.0E+00,102",
    ));
    let mut scanner = Scanner34970a::open(
        &peer.path,
        fast(Scanner34970a::default_settings()),
        Scanner34970aOptions::default(),
    )
    .unwrap();
    assert!(matches!(
        scanner.read_volts().unwrap_err(),
        Error::Garbled { .. }
    ));
}

#[test]
fn scanner_reconnect_resends_the_setup() {
    let peer = Peer::start(scpi(
        "Agilent,34970A,0,1",
        NO_ERROR,
        "+1.0,101,+2.0,102,+3.0,103",
    ));
    let mut scanner = Scanner34970a::open(
        &peer.path,
        fast(Scanner34970a::default_settings()),
        Scanner34970aOptions::default(),
    )
    .unwrap();
    let first = peer.lines();
    peer.clear();
    scanner.reconnect().unwrap();
    assert_eq!(peer.lines(), first);
}

// ---------------------------------------------------------------- ND 28x / ND 1100

fn open_readout(peer: &Peer, style: NdStyle) -> NdReadout {
    let options = NdReadoutOptions {
        style,
        ..Default::default()
    };
    NdReadout::open(
        &peer.path,
        fast(NdReadout::default_settings(style)),
        options,
    )
    .unwrap()
}

#[test]
fn nd28x_request_is_one_stx_byte() {
    // Every byte the driver sends is recorded on its own, raw: the request must be STX
    // (Ctrl-B) alone, with no line terminator after it.
    let mut replies = vec![
        b"+   45.0001    \r\n".to_vec(),
        b"-   90.0000    \r\n".to_vec(),
        b"+  400.5000    \r\n".to_vec(),
    ]
    .into_iter();
    let peer = common::RawPeer::start(
        common::RawPeer::fixed(1),
        Box::new(move |byte: &[u8]| (byte == [0x02]).then(|| replies.next()).flatten()),
    );
    let mut head = NdReadout::open(
        &peer.path,
        fast(NdReadout::default_settings(NdStyle::Nd28x)),
        NdReadoutOptions {
            style: NdStyle::Nd28x,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(head.identity(), None);
    assert!((head.read_deg().unwrap() - 45.0001).abs() < 1e-9);
    assert!((head.read_deg().unwrap() - 270.0).abs() < 1e-9);
    assert!((head.read_deg().unwrap() - 40.5).abs() < 1e-9);
    assert_eq!(
        peer.messages(),
        vec![vec![0x02u8]; 3],
        "three STX bytes, nothing else"
    );
}

#[test]
fn scpi_and_smc100_commands_end_as_their_manuals_say() {
    // The 34401A: commands end in LF (the User's Guide's RS-232 notes); recorded raw.
    let mut answers = vec![
        format!("{HP_34401A}\r\n").into_bytes(),
        format!("{NO_ERROR}\r\n").into_bytes(),
    ]
    .into_iter();
    let peer = common::RawPeer::start(
        common::RawPeer::lines_ended_by(b'\n'),
        Box::new(move |line: &[u8]| {
            if line.ends_with(b"?") {
                answers.next()
            } else {
                None
            }
        }),
    );
    let _ = Dmm34401a::open(
        &peer.path,
        fast(Dmm34401a::default_settings()),
        Dmm34401aOptions::default(),
    );
    let messages = peer.messages();
    assert!(!messages.is_empty());
    for m in &messages {
        assert!(
            !m.contains(&b'\r'),
            "no CR before the LF: {:?}",
            String::from_utf8_lossy(m)
        );
    }
    // The SMC100: every command ends in CR LF.
    let peer = common::RawPeer::start(
        common::RawPeer::lines_ended_by(b'\n'),
        Box::new(move |line: &[u8]| match line {
            b"1VE\r" => Some(b"1VE SMC_CC - Controller-driver version  3. 1. 2\r\n".to_vec()),
            b"1TE\r" => Some(b"1TE@\r\n".to_vec()),
            b"1TS\r" => Some(b"1TS000032\r\n".to_vec()),
            _ => None,
        }),
    );
    Smc100::open(
        &peer.path,
        fast(Smc100::default_settings()),
        Smc100Options::default(),
    )
    .unwrap();
    assert_eq!(
        peer.messages(),
        [b"1VE\r".to_vec(), b"1TE\r".to_vec(), b"1TS\r".to_vec()],
        "each command, then CR LF"
    );
}

#[test]
fn nd1100_reads_degrees_minutes_seconds() {
    // The ND 1100's factory default: label, DMS, CR only.
    let peer = Peer::start(|_| Some(b"A    45.00.01     \r".to_vec()));
    let mut head = open_readout(&peer, NdStyle::Nd1100);
    assert!((head.read_deg().unwrap() - (45.0 + 1.0 / 3600.0)).abs() < 1e-9);
}

#[test]
fn nd_fault_garbage_and_timeout() {
    let peer = Peer::start(|_| Some(b"+   45.0001 ?  \r\n".to_vec()));
    let error = open_readout(&peer, NdStyle::Nd28x).read_deg().unwrap_err();
    assert!(
        matches!(&error, Error::Fault { port, .. } if *port == peer.path),
        "{error:?}"
    );

    let peer = Peer::start(|_| Some(b"+ 45,0001 D\r\n".to_vec()));
    let error = open_readout(&peer, NdStyle::Nd28x).read_deg().unwrap_err();
    assert!(
        matches!(&error, Error::Garbled { reply, .. }
            if reply == "\"+ 45,0001 D\" (hex 2B 20 34 35 2C 30 30 30 31 20 44)"),
        "{error:?}"
    );

    let peer = Peer::start(|_| None);
    let settings = PortSettings {
        timeout_ms: 80,
        ..fast(NdReadout::default_settings(NdStyle::Nd28x))
    };
    let mut head = NdReadout::open(&peer.path, settings, NdReadoutOptions::default()).unwrap();
    let error = head.read_deg().unwrap_err();
    assert!(
        matches!(&error, Error::Timeout { command, .. } if command.starts_with("STX")),
        "{error:?}"
    );
}

#[test]
fn nd_reconnect_reopens() {
    let peer = Peer::start(|_| Some(b"+   10.0000    \r\n".to_vec()));
    let mut head = open_readout(&peer, NdStyle::Nd28x);
    head.reconnect().unwrap();
    assert!((head.read_deg().unwrap() - 10.0).abs() < 1e-9);
}

// ---------------------------------------------------------------- SMC100

/// A tiny SMC100 emulator: homing and moves finish after `polls` state queries.
struct Stage {
    address: u8,
    state: u8,
    flags: u16,
    position_deg: f64,
    target_deg: f64,
    busy_polls: usize,
    polls: usize,
    last_error: char,
    refuse_moves: bool,
    fault_on_move: bool,
    home_fails: bool,
}

impl Stage {
    fn new(state: u8) -> Stage {
        Stage {
            address: 1,
            state,
            flags: 0,
            position_deg: 0.0,
            target_deg: 0.0,
            busy_polls: 0,
            polls: 2,
            last_error: '@',
            refuse_moves: false,
            fault_on_move: false,
            home_fails: false,
        }
    }

    fn answer(&mut self, line: &str) -> Option<Vec<u8>> {
        let body = line.strip_prefix(&self.address.to_string())?;
        let reply = |text: String| Some(format!("{}{text}\r\n", self.address).into_bytes());
        match body {
            "OR" => {
                self.state = 0x1E;
                self.target_deg = 0.0;
                self.busy_polls = self.polls;
                None
            }
            "ST" => {
                self.state = 0x33;
                None
            }
            "VE" => reply("VE SMC_CC - Controller-driver version  3. 1. 2".to_string()),
            "TE" => {
                let letter = std::mem::replace(&mut self.last_error, '@');
                reply(format!("TE{letter}"))
            }
            "TP" => reply(format!("TP{}", self.position_deg)),
            "TS" => {
                if self.busy_polls > 0 {
                    self.busy_polls -= 1;
                    if self.busy_polls == 0 {
                        if self.home_fails && self.state == 0x1E {
                            self.state = 0x0B;
                        } else if self.fault_on_move {
                            self.state = 0x3D;
                            self.flags = 0x0020;
                        } else {
                            self.state = 0x33;
                            self.position_deg = self.target_deg;
                        }
                    }
                }
                reply(format!("TS{:04X}{:02X}", self.flags, self.state))
            }
            _ if body.starts_with("PA") => {
                if self.refuse_moves || self.state == 0x0A {
                    self.last_error = 'H';
                } else {
                    self.target_deg = body[2..].parse().unwrap();
                    self.state = 0x28;
                    self.busy_polls = self.polls;
                }
                None
            }
            _ => {
                self.last_error = 'A';
                None
            }
        }
    }
}

fn stage_peer(mut stage: Stage) -> Peer {
    Peer::start(move |line| stage.answer(line))
}

fn stage_options() -> Smc100Options {
    Smc100Options {
        poll_interval_ms: 2,
        move_timeout_ms: 300,
        home_timeout_ms: 300,
        ..Default::default()
    }
}

fn open_stage(peer: &Peer, options: Smc100Options) -> Smc100 {
    Smc100::open(&peer.path, fast(Smc100::default_settings()), options).unwrap()
}

#[test]
fn stage_setup_home_and_move() {
    let peer = stage_peer(Stage::new(0x0A));
    let mut stage = open_stage(&peer, stage_options());
    assert_eq!(peer.lines(), ["1VE", "1TE", "1TS"]);
    assert_eq!(
        stage.identity(),
        Some("SMC_CC - Controller-driver version  3. 1. 2")
    );
    assert_eq!(stage.state().unwrap().state, StageState::NotReferenced);
    stage.home().unwrap();
    assert!(peer.lines().contains(&"1OR".to_owned()));
    assert_eq!(
        stage.state().unwrap(),
        StageStatus {
            state: StageState::Ready,
            faults: vec![]
        }
    );

    peer.clear();
    stage.move_to_deg(45.0).unwrap();
    let lines = peer.lines();
    assert_eq!(lines[..2], ["1PA45", "1TE"]);
    assert!(
        lines.iter().filter(|l| *l == "1TS").count() >= 2,
        "{lines:?}"
    );
    assert_eq!(lines.last().unwrap(), "1TP");
    assert_eq!(stage.position_deg().unwrap(), 45.0);
}

#[test]
fn stage_failed_homing_is_a_fault() {
    let mut emulator = Stage::new(0x0A);
    emulator.home_fails = true;
    let peer = stage_peer(emulator);
    let mut stage = open_stage(&peer, stage_options());
    let error = stage.home().unwrap_err();
    assert!(
        matches!(&error, Error::Fault { detail, .. } if detail.contains("NotReferenced")),
        "{error:?}"
    );
}

#[test]
fn stage_home_when_ready_sends_no_or() {
    let peer = stage_peer(Stage::new(0x33));
    let mut stage = open_stage(&peer, stage_options());
    stage.home().unwrap();
    assert!(!peer.lines().contains(&"1OR".to_owned()));
}

#[test]
fn stage_refused_move_is_an_instrument_error() {
    let peer = stage_peer(Stage::new(0x0A));
    let mut stage = open_stage(&peer, stage_options());
    let error = stage.move_to_deg(10.0).unwrap_err();
    match &error {
        Error::Instrument {
            code,
            text,
            command,
            ..
        } => {
            assert_eq!(*code, InstrumentCode::Letter('H'));
            assert!(text.contains("NOT REFERENCED"), "{text}");
            assert_eq!(command, "1PA10");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn stage_move_timeout_stops_the_stage() {
    let mut emulator = Stage::new(0x33);
    emulator.polls = usize::MAX;
    let peer = stage_peer(emulator);
    let options = Smc100Options {
        move_timeout_ms: 60,
        ..stage_options()
    };
    let mut stage = open_stage(&peer, options);
    let started = Instant::now();
    let error = stage.move_to_deg(90.0).unwrap_err();
    trical_testkit::assert_gave_up_after(
        started.elapsed(),
        Duration::from_millis(60),
        "the SMC100's move that never ends",
    );
    assert!(
        matches!(&error, Error::Timeout { command, timeout_ms: 60, .. } if command.contains("1PA90")),
        "{error:?}"
    );
    std::thread::sleep(Duration::from_millis(20));
    assert_eq!(peer.lines().last().unwrap(), "1ST");
}

#[test]
fn stage_fault_during_move() {
    let mut emulator = Stage::new(0x33);
    emulator.fault_on_move = true;
    let peer = stage_peer(emulator);
    let mut stage = open_stage(&peer, stage_options());
    let error = stage.move_to_deg(90.0).unwrap_err();
    assert!(
        matches!(&error, Error::Fault { detail, .. } if detail.contains("following error")),
        "{error:?}"
    );
    assert!(stage.state().unwrap().is_fault());
}

#[test]
fn stage_address_is_configurable_and_stop_is_sent() {
    let mut emulator = Stage::new(0x33);
    emulator.address = 2;
    let peer = stage_peer(emulator);
    let options = Smc100Options {
        address: 2,
        ..stage_options()
    };
    let mut stage = open_stage(&peer, options);
    stage.move_to_deg(12.5).unwrap();
    stage.stop().unwrap();
    assert_eq!(stage.position_deg().unwrap(), 12.5);
    let lines = peer.lines();
    assert!(lines.iter().all(|l| l.starts_with('2')), "{lines:?}");
    assert!(
        lines.contains(&"2PA12.5".to_owned()) && lines.contains(&"2ST".to_owned()),
        "{lines:?}"
    );
}

#[test]
fn stage_reconnect_reruns_setup() {
    let peer = stage_peer(Stage::new(0x33));
    let mut stage = open_stage(&peer, stage_options());
    peer.clear();
    stage.reconnect().unwrap();
    assert_eq!(peer.lines(), ["1VE", "1TE", "1TS"]);
}

// ---------------------------------------------------------------- by kind

#[test]
fn any_instrument_by_kind_name() {
    let peer = Peer::start(scpi(HP_34401A, NO_ERROR, "+4.0E+00"));
    let kind: InstrumentKind = "dmm-34401a".parse().unwrap();
    let mut instrument = kind
        .open(&peer.path, fast(kind.default_settings()))
        .unwrap();
    assert_eq!(instrument.instrument().identity(), Some(HP_34401A));
    assert_eq!(instrument.read().unwrap(), [4.0]);

    let peer = Peer::start(|_| Some(b"+   12.0000    \r\n".to_vec()));
    let kind = InstrumentKind::ReadoutNd28x;
    let mut instrument = kind
        .open(&peer.path, fast(kind.default_settings()))
        .unwrap();
    assert_eq!(instrument.read().unwrap(), [12.0]);
}

#[test]
fn drivers_are_send() {
    fn assert_send<T: Send>() {}
    assert_send::<Dmm34401a>();
    assert_send::<Scanner34970a>();
    assert_send::<NdReadout>();
    assert_send::<Smc100>();
    assert_send::<Box<dyn Voltmeter>>();
}
