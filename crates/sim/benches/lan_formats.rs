//! Readings per second per channel through the real drivers, against the emulators at time
//! scale 1 (real time): a 34465A on a loopback socket (`FORM:DATA REAL,64` against ASCII) and a
//! 3458A behind the emulated Prologix adapter on a pty (`OFORMAT DREAL` against ASCII), at NPLC
//! 0.02 (0.4 ms a reading) and NPLC 10 (200 ms). Each is also given as a fraction of what the
//! integration time alone allows (50 / NPLC readings a second).
//!
//! Run: `cargo bench -p trical-sim --bench lan_formats` (prints the table and the ratios).

use std::time::Instant;

use trical_instruments::{
    DataFormat, Dmm34465a, Dmm34465aOptions, Dmm3458a, Dmm3458aOptions, OutputFormat, PortSettings,
    TriggerSource, Voltmeter,
};
use trical_sim::{Role, SimBench, SimConfig, Voltmeters};

/// Readings per second of `read` (which takes `per_read` readings), over `rounds` reads.
fn rate(rounds: u32, per_read: u32, mut read: impl FnMut() -> usize) -> f64 {
    let started = Instant::now();
    let mut total = 0usize;
    for _ in 0..rounds {
        total += read();
    }
    assert_eq!(total, (rounds * per_read) as usize);
    total as f64 / started.elapsed().as_secs_f64()
}

fn main() {
    let quick = !std::env::args().any(|a| a == "--bench");
    // (NPLC, readings per trigger, triggers)
    let cases: &[(f64, u32, u32)] = if quick {
        &[(0.02, 50, 1), (10.0, 2, 1)]
    } else {
        &[(0.02, 2000, 3), (10.0, 10, 2)]
    };
    let settings = PortSettings {
        timeout_ms: 5000,
        ..Dmm34465a::default_settings()
    };
    let mut config = SimConfig::for_tests(1.0);
    config.instruments.voltmeters = Voltmeters::Three34465a;
    let lan = SimBench::start(config).expect("LAN bench");
    let resource = lan.port(Role::DmmX).expect("a 34465A");
    let mut config = SimConfig::for_tests(1.0);
    config.instruments.voltmeters = Voltmeters::Three3458a;
    let gpib = SimBench::start(config).expect("GPIB bench");
    let adapter = format!(
        "prologix:{}",
        gpib.port(Role::GpibAdapter).expect("adapter")
    );

    println!("meter / link             | NPLC  | format  | readings/s | of the integration limit");
    for &(nplc, samples, rounds) in cases {
        let limit = 50.0 / nplc;
        let mut pair = Vec::new();
        for format in [DataFormat::Real64, DataFormat::Ascii] {
            let options = Dmm34465aOptions {
                nplc,
                samples,
                format,
                trigger: TriggerSource::Immediate,
                ..Default::default()
            };
            let mut dmm = Dmm34465a::open(&resource, settings.clone(), options).expect("34465A");
            let r = rate(rounds, samples, || dmm.read_volts().expect("reading").len());
            println!(
                "34465A / raw socket      | {nplc:<5} | {:<7} | {r:>10.1} | {:.3}",
                format!("{format:?}"),
                r / limit
            );
            pair.push(r);
        }
        println!("  REAL,64 / ASCII at NPLC {nplc}: {:.3}", pair[0] / pair[1]);
        let mut pair = Vec::new();
        for format in [OutputFormat::Dreal, OutputFormat::Ascii] {
            let options = Dmm3458aOptions {
                nplc,
                samples: samples.min(500),
                format,
                ..Default::default()
            };
            let per_read = options.samples;
            let gpib_settings = PortSettings {
                gpib_adapter: Some(adapter.clone()),
                timeout_ms: 5000,
                ..Dmm3458a::default_settings()
            };
            let mut dmm = Dmm3458a::open("GPIB::22::INSTR", gpib_settings, options).expect("3458A");
            let r = rate(rounds, per_read, || {
                dmm.read_volts().expect("reading").len()
            });
            println!(
                "3458A / Prologix (pty)   | {nplc:<5} | {:<7} | {r:>10.1} | {:.3}",
                format!("{format:?}"),
                r / limit
            );
            pair.push(r);
        }
        println!("  DREAL / ASCII at NPLC {nplc}: {:.3}", pair[0] / pair[1]);
    }
}
