//! The ND 28x and ND 1100 readouts over their ptys: exact frames, angle, fault and jitter.

mod common;

use std::time::Duration;

use common::Client;
use trical_sim::{Fault, ReadoutKind, Role, SimBench, SimConfig};

fn frame(client: &mut Client) -> String {
    client.send(&[0x02]);
    let line = client.read_line(Duration::from_secs(2)).expect("a frame");
    String::from_utf8(line).expect("ASCII frame")
}

#[test]
fn nd28x_frame_is_exact() {
    let bench = SimBench::start(SimConfig::for_tests(0.001)).unwrap();
    let mut readout = Client::open(&bench.port(Role::Readout).unwrap());
    assert_eq!(frame(&mut readout), "+    0.0000    \r\n");
    bench.turn_head_to(45.0001).unwrap();
    assert_eq!(frame(&mut readout), "+   45.0001    \r\n");
    bench.turn_head_to(-90.0).unwrap();
    assert_eq!(frame(&mut readout), "+  270.0000    \r\n");
    // Other bytes are ignored; two STX give two frames.
    readout.send(b"hello\r\n");
    readout.expect_silence(Duration::from_millis(100));
    readout.send(&[0x02, 0x02]);
    assert_eq!(
        readout.read_line(Duration::from_secs(1)).unwrap(),
        b"+  270.0000    \r\n"
    );
    assert_eq!(
        readout.read_line(Duration::from_secs(1)).unwrap(),
        b"+  270.0000    \r\n"
    );
    bench.inject(Fault::EncoderError { active: true }).unwrap();
    assert_eq!(frame(&mut readout), "+  270.0000 ?  \r\n");
    bench.inject(Fault::EncoderError { active: false }).unwrap();
    assert_eq!(frame(&mut readout), "+  270.0000    \r\n");
}

#[test]
fn nd28x_reads_the_true_shaft_with_its_resolution() {
    let mut config = SimConfig::for_tests(0.001);
    config.bench.angle_setting_sigma_arcsec = 10.0;
    let bench = SimBench::start(config).unwrap();
    let mut readout = Client::open(&bench.port(Role::Readout).unwrap());
    bench.turn_head_to(135.0).unwrap();
    let shaft = bench.truth().shaft_deg;
    let text = frame(&mut readout);
    let shown: f64 = text[1..11].trim().parse().unwrap();
    assert!((shown - shaft).abs() <= 0.00005 + 1e-9, "{text} vs {shaft}");
}

#[test]
fn nd1100_shows_degrees_minutes_seconds() {
    let mut config = SimConfig::for_tests(0.001);
    config.instruments.readout = ReadoutKind::Nd1100;
    let bench = SimBench::start(config).unwrap();
    let mut readout = Client::open(&bench.port(Role::Readout).unwrap());
    // The factory default: label A, DMS, CR only (no LF).
    let mut cr_frame = |expected: &str| {
        readout.send(&[0x02]);
        let got = readout.read_bytes(expected.len(), Duration::from_secs(2));
        assert_eq!(String::from_utf8_lossy(&got), expected);
    };
    bench.turn_head_to(45.0 + 1.0 / 3600.0).unwrap();
    cr_frame("A    45.00.01     \r");
    bench.turn_head_to(359.5).unwrap();
    cr_frame("A   359.30.00     \r");
}

#[test]
fn encoder_jitter_wanders_within_its_amplitude() {
    let bench = SimBench::start(SimConfig::for_tests(0.001)).unwrap();
    let mut readout = Client::open(&bench.port(Role::Readout).unwrap());
    bench.turn_head_to(90.0).unwrap();
    bench
        .inject(Fault::EncoderJitter {
            amplitude_arcsec: 5.0,
        })
        .unwrap();
    let shown: Vec<f64> = (0..30)
        .map(|_| frame(&mut readout)[1..11].trim().parse().unwrap())
        .collect();
    assert!(shown
        .iter()
        .all(|a| (a - 90.0).abs() <= 5.0 / 3600.0 + 0.00005));
    assert!(shown.iter().any(|a| *a != shown[0]), "no jitter: {shown:?}");
    bench
        .inject(Fault::EncoderJitter {
            amplitude_arcsec: 0.0,
        })
        .unwrap();
    assert_eq!(frame(&mut readout), "+   90.0000    \r\n");
}

#[test]
fn the_operator_turns_the_head_after_the_delay() {
    let mut config = SimConfig::for_tests(0.01);
    config.operator.delay_s = 10.0; // 100 ms wall
    let bench = SimBench::start(config).unwrap();
    fn assert_send_sync<T: Send + Sync>(_: &T) {}
    assert_send_sync(&bench);
    let mut readout = Client::open(&bench.port(Role::Readout).unwrap());
    bench.announce_target(90.0).unwrap();
    assert_eq!(bench.truth().pending_target_deg, Some(90.0));
    assert_eq!(frame(&mut readout), "+    0.0000    \r\n");
    std::thread::sleep(Duration::from_millis(150));
    assert_eq!(frame(&mut readout), "+   90.0000    \r\n");
    assert_eq!(bench.truth().pending_target_deg, None);
}
