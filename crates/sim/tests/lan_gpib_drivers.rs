//! Contract test of the LAN and GPIB meters: the project's Truevolt and 3458A drivers against
//! the emulated 34465A (raw socket and VXI-11) and the 3458A meters behind one emulated
//! Prologix adapter, reading the simulated block's true voltages.

use std::sync::{Arc, Barrier};

use trical_instruments::{
    DataFormat, Dmm34465a, Dmm34465aOptions, Dmm3458a, Dmm3458aOptions, Error, Instrument,
    OutputFormat, PortSettings, TriggerSource, Voltmeter,
};
use trical_sim::{Fault, Role, SimBench, SimConfig, Voltmeters};

fn fast(settings: PortSettings) -> PortSettings {
    PortSettings {
        timeout_ms: 500,
        reconnect_delay_ms: 10,
        ..settings
    }
}

fn lan_bench() -> trical_sim::RunningBench {
    let mut config = SimConfig::for_tests(0.001);
    config.block.noise_v = 1e-5;
    config.instruments.voltmeters = Voltmeters::Three34465a;
    SimBench::start(config).unwrap()
}

fn close_to_truth(values: &[f64], expected: f64) {
    assert!(
        values.iter().all(|v| (v - expected).abs() < 1e-4),
        "{values:?} vs {expected}"
    );
}

#[test]
fn truevolt_over_a_raw_socket_in_real64_and_ascii_and_back_after_a_vanish() {
    let bench = lan_bench();
    bench.turn_head_to(90.0).unwrap();
    let resource = bench.port(Role::DmmY).unwrap();
    assert!(
        resource.starts_with("TCPIP::127.0.0.1::") && resource.ends_with("::SOCKET"),
        "{resource}"
    );
    for format in [DataFormat::Real64, DataFormat::Ascii] {
        let options = Dmm34465aOptions {
            samples: 5,
            nplc: 1.0,
            format,
            ..Default::default()
        };
        let mut dmm =
            Dmm34465a::open(&resource, fast(Dmm34465a::default_settings()), options).unwrap();
        assert!(dmm
            .identity()
            .unwrap()
            .starts_with("Keysight Technologies,34465A,"));
        let values = dmm.read_volts().unwrap();
        assert_eq!(values.len(), 5);
        close_to_truth(&values, bench.truth().voltages_v[1]);
    }
    let mut dmm = Dmm34465a::open(
        &resource,
        fast(Dmm34465a::default_settings()),
        Dmm34465aOptions {
            nplc: 0.2,
            ..Default::default()
        },
    )
    .unwrap();
    bench
        .inject(Fault::Overload {
            role: Role::DmmY,
            count: 1,
        })
        .unwrap();
    assert!(matches!(dmm.read_volts(), Err(Error::Overload { .. })));
    bench.inject(Fault::Vanish { role: Role::DmmY }).unwrap();
    let error = dmm.read_volts().unwrap_err();
    assert!(error.is_link_lost(), "{error:?}");
    assert!(error.to_string().contains(&resource), "{error}");
    let refused = Dmm34465a::open(
        &resource,
        fast(Dmm34465a::default_settings()),
        Dmm34465aOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(refused, Error::Open { .. }), "{refused:?}");
    bench.inject(Fault::Reappear { role: Role::DmmY }).unwrap();
    dmm.reconnect().unwrap();
    assert_eq!(dmm.read_volts().unwrap().len(), 1);
}

/// Three meters armed, then triggered together on the bus: their readings are the block's
/// outputs at the same instants (each channel's emulator samples when its trigger came).
#[test]
fn three_truevolts_share_a_bus_trigger() {
    let bench = Arc::new(lan_bench());
    bench.turn_head_to(0.0).unwrap();
    let barrier = Arc::new(Barrier::new(3));
    let threads: Vec<_> = [Role::DmmX, Role::DmmY, Role::DmmZ]
        .into_iter()
        .map(|role| {
            let resource = bench.port(role).unwrap();
            let barrier = Arc::clone(&barrier);
            std::thread::spawn(move || {
                let options = Dmm34465aOptions {
                    samples: 3,
                    nplc: 1.0,
                    trigger: TriggerSource::Bus,
                    ..Default::default()
                };
                let mut dmm =
                    Dmm34465a::open(&resource, fast(Dmm34465a::default_settings()), options)
                        .unwrap();
                assert!(dmm.shares_trigger());
                dmm.arm().unwrap();
                barrier.wait();
                dmm.trigger().unwrap();
                dmm.read_volts().unwrap()
            })
        })
        .collect();
    let truth = bench.truth().voltages_v;
    for (channel, thread) in threads.into_iter().enumerate() {
        let values = thread.join().unwrap();
        assert_eq!(values.len(), 3);
        close_to_truth(&values, truth[channel]);
    }
}

#[test]
fn truevolt_over_vxi11_through_the_portmapper() {
    let mut config = SimConfig::for_tests(0.001);
    config.instruments.voltmeters = Voltmeters::Three34465a;
    config.instruments.vxi11_portmapper = true;
    config.instruments.lan_resource = "vxi11".into();
    config.instruments.lan_hosts = ["127.0.0.31", "127.0.0.32", "127.0.0.33"].map(String::from);
    let bench = SimBench::start(config).unwrap_or_else(|e| {
        panic!("the VXI-11 portmapper binds port 111 of 127.0.0.31 (run as root): {e}")
    });
    bench.turn_head_to(90.0).unwrap();
    let resource = bench.port(Role::DmmZ).unwrap();
    assert_eq!(resource, "TCPIP::127.0.0.33::inst0::INSTR");
    let mut dmm = Dmm34465a::open(
        &resource,
        fast(Dmm34465a::default_settings()),
        Dmm34465aOptions {
            samples: 4,
            nplc: 1.0,
            ..Default::default()
        },
    )
    .unwrap();
    let values = dmm.read_volts().unwrap();
    close_to_truth(&values, bench.truth().voltages_v[2]);
}

#[test]
fn three_3458a_behind_one_prologix_adapter() {
    let mut config = SimConfig::for_tests(0.001);
    config.block.noise_v = 1e-5;
    config.instruments.voltmeters = Voltmeters::Three3458a;
    let bench = Arc::new(SimBench::start(config).unwrap());
    bench.turn_head_to(90.0).unwrap();
    let adapter = format!("prologix:{}", bench.port(Role::GpibAdapter).unwrap());
    assert_eq!(bench.port(Role::DmmX).unwrap(), "GPIB::22::INSTR");
    let threads: Vec<_> = [
        (Role::DmmX, OutputFormat::Dreal),
        (Role::DmmY, OutputFormat::Ascii),
        (Role::DmmZ, OutputFormat::Dreal),
    ]
    .into_iter()
    .map(|(role, format)| {
        let resource = bench.port(role).unwrap();
        let settings = PortSettings {
            gpib_adapter: Some(adapter.clone()),
            ..fast(Dmm3458a::default_settings())
        };
        std::thread::spawn(move || {
            let options = Dmm3458aOptions {
                samples: 5,
                nplc: 1.0,
                format,
                ..Default::default()
            };
            let mut dmm = Dmm3458a::open(&resource, settings, options).unwrap();
            assert_eq!(dmm.identity(), Some("HP3458A"));
            (0..3)
                .map(|_| dmm.read_volts().unwrap())
                .collect::<Vec<_>>()
        })
    })
    .collect();
    let truth = bench.truth().voltages_v;
    for (channel, thread) in threads.into_iter().enumerate() {
        for values in thread.join().unwrap() {
            assert_eq!(values.len(), 5);
            close_to_truth(&values, truth[channel]);
        }
    }
    // An address nobody answers: the adapter stays silent and the driver names the resource.
    let settings = PortSettings {
        gpib_adapter: Some(adapter.clone()),
        ..fast(Dmm3458a::default_settings())
    };
    let error = Dmm3458a::open("GPIB::5::INSTR", settings, Dmm3458aOptions::default()).unwrap_err();
    assert!(matches!(error, Error::Timeout { .. }), "{error:?}");
    assert!(
        error.to_string().contains("GPIB::5::INSTR via prologix:"),
        "{error}"
    );
}
