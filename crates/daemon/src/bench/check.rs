//! `tricald check`: open every configured instrument, print its identity and one reading, and
//! exit non-zero with the reason when any fails.

use std::process::ExitCode;

use crate::bench::hardware::Voltmeters;
use crate::config::Config;

/// Runs the check and prints one line per instrument.
pub fn run(config: &Config) -> ExitCode {
    let sim = match crate::bench::wiring::start_sim(config) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("tricald check: {e}");
            return ExitCode::from(4);
        }
    };
    let hardware = match crate::bench::wiring::hardware(config, sim.as_deref()) {
        Ok(h) => h,
        Err(e) => {
            eprintln!("tricald check: {e}");
            return ExitCode::from(4);
        }
    };
    let mut failures = 0;
    let mut report = |name: &str, port: &str, outcome: Result<String, String>| match outcome {
        Ok(text) => println!("ok    {name:<8} {port}  {text}"),
        Err(e) => {
            failures += 1;
            println!("FAIL  {name:<8} {port}  {e}");
        }
    };
    let angle = hardware.read_angle_deg();
    report(
        "readout",
        hardware.readout.port(),
        angle
            .map(|a| format!("{a:.4} deg"))
            .map_err(|e| e.to_string()),
    );
    let meters: Vec<_> = match &hardware.voltmeters {
        Voltmeters::Three(m) => m.iter().collect(),
        Voltmeters::Scanner(s) => vec![s],
    };
    for meter in meters {
        let reading = meter.call(|v| v.read_volts());
        let identity = meter.status().identity.unwrap_or_default();
        report(
            meter.name(),
            meter.port(),
            reading
                .map(|v| format!("{identity}  {v:?} V"))
                .map_err(|e| e.to_string()),
        );
    }
    if let Some(stage) = &hardware.stage {
        report(
            "stage",
            stage.port(),
            stage
                .call(|s| s.position_deg())
                .map(|p| format!("at {p:.4} deg"))
                .map_err(|e| e.to_string()),
        );
    }
    if failures == 0 {
        ExitCode::SUCCESS
    } else {
        eprintln!("tricald check: {failures} instrument(s) failed");
        ExitCode::from(5)
    }
}
