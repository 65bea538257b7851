//! Every emulator takes any bytes without panicking (property tests on the byte handlers,
//! without pseudo-terminals).

use proptest::prelude::*;

use crate::bench::build_shared;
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
        Box::new(Readout::new(Display::Decimal(4), shared.clone())),
        Box::new(Readout::new(Display::Dms, shared.clone())),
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
                prop_assert!(reply.ends_with(b"\r\n"));
            }
        }
    }
}
