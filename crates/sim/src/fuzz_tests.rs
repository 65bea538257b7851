//! Every emulator takes any bytes without panicking (property tests on the byte handlers,
//! without pseudo-terminals).

use proptest::prelude::*;

use crate::bench::build_shared;
use crate::chamber::WatlowF4;
use crate::config::{SimConfig, StageConfig};
use crate::dmm34401a::Dmm34401a;
use crate::pty::Emulator;
use crate::readout::{Display, Readout};
use crate::role::Role;
use crate::scanner34970a::Scanner34970a;
use crate::smc100::Smc100;

const TOKENS: &[&str] = &[
    "SYST:REM\n",
    "READ?\n",
    "SAMP:COUN 3\n",
    "CONF:VOLT:DC 10,1e-5",
    ",(@101:103)",
    "(@",
    ":",
    ";",
    "?",
    "VOLT:DC:NPLC 0.02\n",
    "TRIG:COUN 2\n",
    "*IDN?\n",
    "*RST\n",
    "SYST:ERR?\n",
    "INIT\n",
    "FETC?\n",
    "\r\n",
    "1OR\r\n",
    "1PA",
    "1TS?\r\n",
    "1TE\r\n",
    "1MM",
    "0",
    "1",
    "-1e308",
    "nan",
    "\u{2}",
    "\u{0}",
    "é",
    "ROUT:SCAN (@101,103)\n",
    "MEAS:VOLT:DC? 1,MAX,(@102)\n",
];

fn input() -> impl Strategy<Value = Vec<u8>> {
    let token = prop_oneof![
        prop::sample::select(TOKENS).prop_map(|t| t.as_bytes().to_vec()),
        prop::collection::vec(any::<u8>(), 0..8),
    ];
    prop::collection::vec(token, 0..40).prop_map(|parts| parts.concat())
}

fn emulators() -> Vec<Box<dyn Emulator>> {
    let mut config = SimConfig::for_tests(1e-7);
    config.instruments.stage = Some(StageConfig::default());
    let shared = build_shared(&config);
    vec![
        Box::new(Dmm34401a::new(Role::DmmX, 0, shared.clone())),
        Box::new(Scanner34970a::new([101, 102, 103], shared.clone())),
        Box::new(Readout::new(Display::nd28x(), shared.clone())),
        Box::new(Readout::new(Display::nd1100(), shared.clone())),
        Box::new(Smc100::new(1, shared)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn any_bytes_are_handled(bytes in input()) {
        for mut emulator in emulators() {
            let mut replies: Vec<Vec<u8>> = Vec::new();
            emulator.on_bytes(&bytes, &mut replies);
            emulator.reset_input();
            emulator.on_bytes(&bytes, &mut replies);
            for reply in &replies {
                // Every emulator ends its lines in CR LF, but the ND 1100's factory default is CR.
                prop_assert!(reply.ends_with(b"\r\n") || reply.ends_with(b"     \r"));
            }
        }
    }
}

/// Modbus-like input: whole requests (valid CRC, sometimes another address or function, or a
/// value out of range), fragments, garbage.
fn modbus_input() -> impl Strategy<Value = Vec<Vec<u8>>> {
    let request = (
        prop::sample::select(vec![0u8, 1, 2, 247]),
        prop::sample::select(vec![
            0x01u8, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x0F, 0x10, 0x11, 0x16, 0x17, 0x2B, 0x42,
            0x83, 0xFF,
        ]),
        prop::sample::select(vec![0u16, 99, 100, 101, 104, 300, 65535]),
        any::<u16>(),
        any::<bool>(),
    )
        .prop_map(|(slave, function, register, word, good_crc)| {
            let mut frame = vec![slave, function];
            frame.extend_from_slice(&register.to_be_bytes());
            frame.extend_from_slice(&word.to_be_bytes());
            let crc = modbus_core::rtu::crc16(&frame);
            frame.extend_from_slice(&(if good_crc { crc } else { !crc }).to_be_bytes());
            frame
        });
    let part = prop_oneof![
        4 => request,
        1 => prop::collection::vec(any::<u8>(), 0..12),
        1 => prop::collection::vec(any::<u8>(), 250..300),
    ];
    prop::collection::vec(part, 0..12)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn the_chamber_takes_any_bytes_and_answers_valid_frames(parts in modbus_input(), idle_after in any::<prop::sample::Index>()) {
        let config = SimConfig::for_tests(1e-7).with_thermal_example();
        let shared = build_shared(&config);
        let mut chamber = WatlowF4::new(config.instruments.chamber.unwrap(), shared);
        let mut replies: Vec<Vec<u8>> = Vec::new();
        let idle_at = if parts.is_empty() { 0 } else { idle_after.index(parts.len()) };
        for (i, part) in parts.iter().enumerate() {
            chamber.on_bytes(part, &mut replies);
            if i == idle_at {
                chamber.on_idle(&mut replies);
            }
        }
        chamber.on_idle(&mut replies);
        chamber.reset_input();
        for reply in &replies {
            prop_assert!((5..=256).contains(&reply.len()), "{:02X?}", reply);
            prop_assert_eq!(reply[0], 1, "only slave 1 answers, never a broadcast");
            let n = reply.len() - 2;
            prop_assert_eq!(modbus_core::rtu::crc16(&reply[..n]).to_be_bytes(), [reply[n], reply[n + 1]]);
        }
    }
}
