//! Contract and physics tests of the thermal chamber through the project's real drivers over
//! real pseudo-terminals: the Watlow F4 driver against the chamber emulator (registers,
//! exceptions, CRC errors, silence, reconnect), the air's and the block's responses to a
//! set-point step in scaled time, and the block's voltages read by the real 34401A driver at two
//! temperatures against the configured temperature coefficients.

use std::time::{Duration, Instant};

use nalgebra::Vector3;
use trical_instruments::{
    Chamber, Dmm34401a, Dmm34401aOptions, Error, Instrument, PortSettings, Voltmeter, WatlowF4,
    WatlowOptions,
};
use trical_sim::thermal::step_response_c;
use trical_sim::{ChamberConfig, Fault, Role, RunningBench, SimBench, SimConfig};

/// Fast settings: 115200 baud (the inter-frame silence is then 1.75 ms), short timeouts.
fn settings() -> PortSettings {
    PortSettings {
        baud: 115_200,
        timeout_ms: 300,
        reconnect_delay_ms: 10,
        ..WatlowF4::default_settings()
    }
}

fn options() -> WatlowOptions {
    WatlowOptions {
        timeout_ms: 100,
        input2_register: Some(104),
        ..WatlowOptions::default()
    }
}

fn bench_with_chamber(time_scale: f64, chamber: ChamberConfig) -> RunningBench {
    let mut config = SimConfig::for_tests(time_scale);
    config.block.noise_v = 0.0;
    config.instruments.chamber = Some(chamber);
    SimBench::start(config).unwrap()
}

fn open(bench: &RunningBench) -> WatlowF4 {
    WatlowF4::open(&bench.port(Role::Chamber).unwrap(), settings(), options()).unwrap()
}

#[test]
fn driver_reads_the_process_value_and_writes_the_set_point() {
    let bench = bench_with_chamber(0.001, ChamberConfig::default());
    let mut chamber = open(&bench);
    assert!((chamber.read_temperature_c().unwrap() - 20.0).abs() < 0.051);
    assert!((chamber.read_set_point_c().unwrap() - 20.0).abs() < 1e-9);
    chamber.set_point_c(-40.04).unwrap();
    assert!((chamber.read_set_point_c().unwrap() + 40.0).abs() < 1e-9);
    assert_eq!(bench.chamber_set_point_c(), Some(-40.0));
    let block = chamber.read_input2_c().unwrap().unwrap();
    assert!(
        (block - bench.block_temperature_c()).abs() < 0.06,
        "{block}"
    );
    // Refused before sending: the emulator's set point does not change.
    assert!(matches!(
        chamber.set_point_c(f64::NAN),
        Err(Error::Config { .. })
    ));
    assert!(matches!(
        chamber.set_point_c(250.0),
        Err(Error::Config { .. })
    ));
    assert_eq!(bench.chamber_set_point_c(), Some(-40.0));
}

#[test]
fn exceptions_crc_errors_and_silence_are_typed() {
    let bench = bench_with_chamber(0.001, ChamberConfig::default());
    let path = bench.port(Role::Chamber).unwrap();

    // A register the controller does not have: exception 02 naming it (from the set-up).
    let error = WatlowF4::open(
        &path,
        settings(),
        WatlowOptions {
            pv_register: 101,
            ..options()
        },
    )
    .unwrap_err();
    assert!(
        matches!(
            error,
            Error::ModbusException {
                code: 2,
                register: 101,
                function: 3,
                slave: 1,
                ..
            }
        ),
        "{error}"
    );
    assert_eq!(
        error.to_string(),
        format!("{path}: illegal data address (2) from Modbus slave 1, register 101 (function 03)")
    );

    // A driver whose range is wider than the controller's: exception 03 from the controller.
    let mut chamber = WatlowF4::open(
        &path,
        settings(),
        WatlowOptions {
            set_point_max_c: 300.0,
            ..options()
        },
    )
    .unwrap();
    let error = chamber.set_point_c(250.0).unwrap_err();
    assert!(
        matches!(
            error,
            Error::ModbusException {
                code: 3,
                register: 300,
                ..
            }
        ),
        "{error}"
    );
    assert!(
        error.to_string().contains("illegal data value (3)"),
        "{error}"
    );

    bench
        .inject(Fault::CorruptCrc {
            role: Role::Chamber,
            count: 1,
        })
        .unwrap();
    let error = chamber.read_temperature_c().unwrap_err();
    assert!(matches!(error, Error::Crc { .. }), "{error}");
    assert!(error.is_retryable());

    bench
        .inject(Fault::GarbleReplies {
            role: Role::Chamber,
            count: 1,
        })
        .unwrap();
    let error = chamber.read_temperature_c().unwrap_err();
    assert!(error.is_retryable(), "{error}");

    bench
        .inject(Fault::DropReplies {
            role: Role::Chamber,
            count: 1,
        })
        .unwrap();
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
        "the emulated chamber's dropped reply",
    );

    // The next request is answered again.
    assert!(chamber.read_temperature_c().is_ok());
}

#[test]
fn driver_reconnects_after_the_port_comes_back() {
    let links = tempfile::tempdir().unwrap();
    let mut config = SimConfig::for_tests(0.001);
    config.instruments.chamber = Some(ChamberConfig::default());
    config.links_dir = Some(links.path().to_path_buf());
    let bench = SimBench::start(config).unwrap();
    let mut chamber = open(&bench);
    bench
        .inject(Fault::Vanish {
            role: Role::Chamber,
        })
        .unwrap();
    assert!(chamber.read_temperature_c().unwrap_err().is_link_lost());
    bench.reappear(Role::Chamber).unwrap();
    chamber.reconnect().unwrap();
    assert!((chamber.read_temperature_c().unwrap() - 20.0).abs() < 0.051);
}

/// One reading through the driver, with the simulated times just before and just after it.
fn timed<T>(bench: &RunningBench, read: impl FnOnce() -> T) -> (f64, T, f64) {
    let before = bench.sim_time_s();
    let value = read();
    (before, value, bench.sim_time_s())
}

#[test]
fn the_air_follows_the_set_point_and_the_block_lags_it() {
    // tau_air 600 s, tau_block 1800 s simulated; 1.5e-4 wall s per simulated s: 2.5 tau_air
    // (1500 s) in 225 ms. A reading takes a few ms of wall time, i.e. some 10..30 simulated
    // seconds: each one is checked against the closed form at both ends of its interval, so
    // the checks hold however slow the machine.
    let bench = bench_with_chamber(1.5e-4, ChamberConfig::default());
    let mut chamber = open(&bench);
    let (tau_air, tau_block) = (600.0, 1800.0);
    // The step took effect somewhere in [t0, t1].
    let (t0, (), t1) = timed(&bench, || chamber.set_point_c(60.0).unwrap());
    let step = |t: f64| step_response_c(20.0, 60.0, tau_air, tau_block, t.max(0.0));
    let half_count = 0.05 + 1e-9;
    // Every reading bounds the time constant: tau = -t / ln(1 - f) for the fraction f of the
    // step it shows (within half a count) and its time t since the step (within its interval).
    let (mut tau_at_least, mut tau_at_most) = (0.0f64, f64::INFINITY);
    let mut samples = 0;
    loop {
        let (start, air, end) = timed(&bench, || chamber.read_temperature_c().unwrap());
        let (b_start, block, b_end) = timed(&bench, || chamber.read_input2_c().unwrap().unwrap());
        // Both responses rise: the value lies between the closed form at the shortest and at
        // the longest possible time since the step.
        let (earliest, latest) = (start - t1, end - t0);
        let (air_lo, air_hi) = (step(earliest).0, step(latest).0);
        assert!(
            air >= air_lo - half_count && air <= air_hi + half_count,
            "air {air} C outside [{air_lo}, {air_hi}] at {earliest:.1}..{latest:.1} s"
        );
        let (block_lo, block_hi) = (step(b_start - t1).1, step(b_end - t0).1);
        assert!(
            block >= block_lo - half_count && block <= block_hi + half_count,
            "block {block} C outside [{block_lo}, {block_hi}]"
        );
        assert!(
            block <= air + half_count,
            "the block lags the air: {block} vs {air}"
        );
        let (f_lo, f_hi) = (
            (air - half_count - 20.0) / 40.0,
            (air + half_count - 20.0) / 40.0,
        );
        if f_lo > 0.05 && f_hi < 0.95 {
            tau_at_least = tau_at_least.max(-earliest / (1.0 - f_hi).ln());
            tau_at_most = tau_at_most.min(-latest / (1.0 - f_lo).ln());
        }
        samples += 1;
        if latest > 2.5 * tau_air {
            let truth = bench.truth();
            let (air_late, block_late) = step(truth.sim_time_s - t0);
            let (air_early, block_early) = step(truth.sim_time_s - t1);
            let air_now = truth.chamber_air_c.unwrap();
            assert!(air_early - 1e-6 <= air_now && air_now <= air_late + 1e-6);
            let block_now = truth.block_temperature_c;
            assert!(block_early - 1e-6 <= block_now && block_now <= block_late + 1e-6);
            assert!(air > 55.0 && block < air - 5.0, "air {air}, block {block}");
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(samples >= 5, "{samples} samples");
    // The readings pin the time constant down around the configured one (typically to 1..2 %;
    // 15 % allowed for a loaded machine, where readings take longer).
    assert!(
        tau_at_least <= tau_air
            && tau_air <= tau_at_most
            && tau_at_most - tau_at_least < 0.15 * tau_air,
        "tau in [{tau_at_least:.1}, {tau_at_most:.1}] s"
    );
}

/// Voltages (one 34401A reading per channel, noise-free) in mounting M1 at `shaft_deg`.
fn read_three(bench: &RunningBench, shaft_deg: f64) -> Vector3<f64> {
    bench.turn_head_to(shaft_deg).unwrap();
    let mut volts = Vector3::zeros();
    for (i, role) in [Role::DmmX, Role::DmmY, Role::DmmZ].into_iter().enumerate() {
        let mut dmm = Dmm34401a::open(
            &bench.port(role).unwrap(),
            PortSettings {
                timeout_ms: 300,
                ..Dmm34401a::default_settings()
            },
            Dmm34401aOptions::default(),
        )
        .unwrap();
        volts[i] = dmm.read_volts().unwrap()[0];
    }
    volts
}

#[test]
fn voltages_follow_the_block_temperature_coefficients() {
    let mut config = SimConfig::for_tests(0.001).with_thermal_example();
    config.block.noise_v = 0.0;
    config.instruments.chamber = None;
    let bench = SimBench::start(config).unwrap();
    let model = bench.temperature_model();
    assert_eq!(model.reference_temperature_c, 20.0);
    assert_eq!(model.first_order_per_c[3], 1.0e-4, "Kxx, the example's");
    for shaft_deg in [0.0, 90.0, 225.0] {
        bench.set_block_temperature_c(20.0).unwrap();
        let cold = read_three(&bench, shaft_deg);
        bench.set_block_temperature_c(45.0).unwrap();
        let hot = read_three(&bench, shaft_deg);
        let a = Vector3::from(bench.truth().specific_force_g);
        let predicted = bench.truth_at(45.0).voltages(&a) - bench.truth_at(20.0).voltages(&a);
        assert_eq!(bench.truth_at(20.0), model.reference);
        for i in 0..3 {
            let measured = hot[i] - cold[i];
            // The 34401A's reply has 9 significant digits: 1e-8 V at 1 V.
            assert!(
                (measured - predicted[i]).abs() < 3e-8,
                "shaft {shaft_deg}, channel {i}: {measured:e} V measured, {:e} V predicted",
                predicted[i]
            );
            assert!(predicted[i].abs() > 1e-4, "the example moves every channel");
        }
    }
}

#[test]
fn the_voltages_use_the_block_temperature_not_the_air() {
    // The air jumps to 60 C (tau 1 s) while the block stays at 20 C (tau ~forever).
    let mut config = SimConfig::for_tests(0.001).with_thermal_example();
    config.block.noise_v = 0.0;
    config.instruments.chamber = Some(ChamberConfig {
        tau_air_s: 1.0,
        tau_block_s: 1e12,
        ..ChamberConfig::default()
    });
    let bench = SimBench::start(config).unwrap();
    let cold = read_three(&bench, 90.0);
    bench.set_chamber_set_point_c(60.0).unwrap();
    std::thread::sleep(Duration::from_millis(30));
    assert!((bench.chamber_air_c().unwrap() - 60.0).abs() < 1e-6);
    assert!((bench.block_temperature_c() - 20.0).abs() < 1e-6);
    let still_cold = read_three(&bench, 90.0);
    assert!((still_cold - cold).norm() < 3e-8, "{still_cold} vs {cold}");
}
