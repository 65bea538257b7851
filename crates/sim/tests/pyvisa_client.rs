//! The simulated 34465A held to what an independent VISA client expects, not only to trical's
//! own driver: pyvisa with pyvisa-py (`tests/python/read_34465a.py`) reads it over a raw socket
//! (`TCPIP::HOST::PORT::SOCKET`) and over VXI-11 (`TCPIP::HOST::inst0::INSTR`, through the
//! emulated portmapper on port 111), as ASCII and as a REAL,64 binary block.

use std::process::Command;

use trical_sim::{Role, SimBench, SimConfig, Voltmeters};

fn read_with_pyvisa(resource: &str, count: usize) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/read_34465a.py");
    let out = Command::new("python3")
        .args([script, resource, &count.to_string()])
        .output()
        .expect("python3 is needed (bash scripts/install-test-deps.sh)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("No module named 'pyvisa"),
        "pyvisa and pyvisa-py are needed: bash scripts/install-test-deps.sh (pip install pyvisa pyvisa-py)"
    );
    assert!(out.status.success(), "pyvisa on {resource}: {stderr}");
    serde_json::from_slice(&out.stdout).unwrap()
}

fn check(json: &serde_json::Value, count: usize, truth_v: f64) {
    assert!(json["identity"]
        .as_str()
        .unwrap()
        .starts_with("Keysight Technologies,34465A,"));
    assert_eq!(json["error"], "+0,\"No error\"");
    for key in ["ascii", "binary"] {
        let values = json[key].as_array().unwrap();
        assert_eq!(values.len(), count, "{key}");
        for v in values {
            let v = v.as_f64().unwrap();
            assert!((v - truth_v).abs() < 1e-4, "{key}: {v} vs {truth_v}");
        }
    }
}

#[test]
fn pyvisa_reads_the_simulated_34465a_over_socket_and_vxi11() {
    let mut config = SimConfig::for_tests(0.001);
    config.block.noise_v = 1e-5;
    config.instruments.voltmeters = Voltmeters::Three34465a;
    config.instruments.vxi11_portmapper = true;
    config.instruments.lan_hosts = ["127.0.0.41", "127.0.0.42", "127.0.0.43"].map(String::from);
    let bench = SimBench::start(config).unwrap_or_else(|e| {
        panic!("the VXI-11 portmapper binds port 111 of 127.0.0.41 (run as root): {e}")
    });
    bench.turn_head_to(90.0).unwrap();
    let truth = bench.truth().voltages_v;
    let ports = bench.lan_ports(Role::DmmX).unwrap();
    let socket = format!(
        "TCPIP::{}::{}::SOCKET",
        ports.socket.ip(),
        ports.socket.port()
    );
    check(&read_with_pyvisa(&socket, 5), 5, truth[0]);
    let vxi11 = "TCPIP::127.0.0.42::inst0::INSTR";
    check(&read_with_pyvisa(vxi11, 3), 3, truth[1]);
}
