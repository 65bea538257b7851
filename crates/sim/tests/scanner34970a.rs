//! The 34970A emulator over its pty: three readings in scan-list order.

mod common;

use common::{is_meter_format, readings, remote, Client};
use trical_sim::{Role, SimBench, SimConfig, Voltmeters};

fn scanner_bench() -> trical_sim::RunningBench {
    let mut config = SimConfig::for_tests(0.001);
    config.instruments.voltmeters = Voltmeters::Scanner34970a;
    config.block.noise_v = 1e-5;
    SimBench::start(config).unwrap()
}

#[test]
fn scan_returns_three_readings_in_list_order() {
    let bench = scanner_bench();
    assert_eq!(bench.roles(), vec![Role::Scanner, Role::Readout]);
    bench.turn_head_to(45.0).unwrap();
    let mut scanner = Client::open(&bench.port(Role::Scanner).unwrap());
    remote(&mut scanner);
    assert_eq!(scanner.query("*IDN?"), "HEWLETT-PACKARD,34970A,0,13-2-2");
    scanner.command("CONF:VOLT:DC 10,0.00001,(@101:103)");
    scanner.command("VOLT:DC:NPLC 1,(@101:103)");
    scanner.command("ROUT:SCAN (@101:103)");
    scanner.command("TRIG:SOUR IMM");
    assert_eq!(scanner.query("SYST:ERR?"), "+0,\"No error\"");
    assert_eq!(scanner.query("ROUT:SCAN?"), "(@101,102,103)");
    assert_eq!(
        scanner.query("VOLT:DC:NPLC? (@101:103)"),
        "+1.000000E+00,+1.000000E+00,+1.000000E+00"
    );
    let reply = scanner.query("READ?");
    assert!(reply.split(',').all(is_meter_format), "{reply}");
    let values = readings(&reply);
    let truth = bench.truth();
    assert_eq!(values.len(), 3);
    for (value, expected) in values.iter().zip(truth.voltages_v) {
        assert!(
            (value - expected).abs() < 6.0 * truth.noise_v,
            "{value} vs {expected}"
        );
    }
    // Another order: z then x.
    scanner.command("ROUT:SCAN (@103,101)");
    let values = readings(&scanner.query("READ?"));
    assert_eq!(values.len(), 2);
    assert!((values[0] - truth.voltages_v[2]).abs() < 1e-4);
    assert!((values[1] - truth.voltages_v[0]).abs() < 1e-4);
    // Two sweeps.
    scanner.command("ROUT:SCAN (@101:103);:TRIG:COUN 2");
    assert_eq!(readings(&scanner.query("READ?")).len(), 6);
}

#[test]
fn scanner_errors() {
    let bench = scanner_bench();
    let mut scanner = Client::open(&bench.port(Role::Scanner).unwrap());
    scanner.command("READ?");
    assert_eq!(
        scanner.query("SYST:ERR?"),
        "+550,\"Command not allowed in local\""
    );
    remote(&mut scanner);
    scanner.command("READ?"); // empty scan list
    assert_eq!(scanner.query("SYST:ERR?"), "-221,\"Settings conflict\"");
    scanner.command("ROUT:SCAN (@101:105)");
    assert_eq!(scanner.query("SYST:ERR?"), "-222,\"Data out of range\"");
    scanner.command("ROUT:SKAN (@101)");
    assert_eq!(scanner.query("SYST:ERR?"), "-113,\"Undefined header\"");
    let reply = scanner.query("MEAS:VOLT:DC? 10,DEF,(@102)");
    assert_eq!(readings(&reply).len(), 1);
}
