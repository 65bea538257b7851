//! One 34401A `READ?` round trip over a pseudo-terminal, against a minimal responder thread
//! on the master end that answers at once. Goal: under 2 ms median.
//!
//! `cargo bench -p trical-instruments --bench roundtrip`; the median is criterion's middle
//! number, and the bench also prints a plain median of 2000 round trips.

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use trical_instruments::serialport::{SerialPort, TTYPort};
use trical_instruments::{Dmm34401a, Dmm34401aOptions, Voltmeter};

/// Answers `*IDN?`, `SYST:ERR?` and `READ?` on the master end until `stop` is set.
fn responder(mut master: TTYPort, stop: Arc<AtomicBool>) {
    master.set_timeout(Duration::from_millis(20)).unwrap();
    let mut pending = Vec::new();
    let mut chunk = [0u8; 256];
    while !stop.load(Ordering::Relaxed) {
        match master.read(&mut chunk) {
            Ok(n) => pending.extend_from_slice(&chunk[..n]),
            Err(_) => continue,
        }
        while let Some(at) = pending.iter().position(|&b| b == b'\n') {
            let line: Vec<u8> = pending.drain(..=at).collect();
            let reply: &[u8] = match &line[..line.len() - 1] {
                b"*IDN?" => b"HEWLETT-PACKARD,34401A,0,11-5-2\r\n",
                b"SYST:ERR?" => b"+0,\"No error\"\r\n",
                b"READ?" => b"+1.23456789E+00\r\n",
                _ => continue,
            };
            master.write_all(reply).unwrap();
        }
    }
}

fn roundtrip(c: &mut Criterion) {
    let (master, slave) = TTYPort::pair().unwrap();
    let path = slave.name().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let thread = {
        let stop = stop.clone();
        std::thread::spawn(move || responder(master, stop))
    };
    let mut dmm = Dmm34401a::open(
        &path,
        Dmm34401a::default_settings(),
        Dmm34401aOptions::default(),
    )
    .unwrap();

    let mut samples: Vec<Duration> = (0..2000)
        .map(|_| {
            let started = Instant::now();
            dmm.read_volts().unwrap();
            started.elapsed()
        })
        .collect();
    samples.sort();
    println!(
        "34401A READ? round trip over a pty: median {:?}, 99th percentile {:?} (goal: median under 2 ms)",
        samples[samples.len() / 2],
        samples[samples.len() * 99 / 100]
    );

    c.bench_function("34401A READ? round trip (pty)", |b| {
        b.iter(|| std::hint::black_box(dmm.read_volts().unwrap()))
    });

    drop(dmm);
    stop.store(true, Ordering::Relaxed);
    thread.join().unwrap();
    drop(slave);
}

criterion_group!(benches, roundtrip);
criterion_main!(benches);
