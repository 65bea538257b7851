//! The daemon's configuration: the shipped files load, defaults, path resolution, gravity,
//! and every kind of bad file is refused with the file, line and field.

use std::path::{Path, PathBuf};

use trical_instruments::{Dmm34401a, FlowControl, Framing, NdStyle, Scanner34970a, Smc100};
use trical_sim::Role;
use trical_solver::gravity::somigliana_gravity_mps2;
use trical_solver::Mounting;
use tricald::config::{
    Config, ConfigError, GravitySource, LogFormat, PlanDefaults, PortRef, StandConfig, StandKind,
    TokenRole, VoltmeterMode, STANDARD_GRAVITY_MPS2,
};

const OPERATOR_SECRET: &str = "op-3f9c1e7d2b8a4f60";
const VIEWER_SECRET: &str = "view-a1b2c3d4e5f60718";

/// A minimal valid file: three 34401A and an ND 28x on real ports.
const MINIMAL: &str = r#"[instruments]
voltmeter_mode = "three-dmm"
dmm_x = { port = "/dev/ttyUSB0" }
dmm_y = { port = "/dev/ttyUSB1" }
dmm_z = { port = "/dev/ttyUSB2" }
readout = { port = "/dev/ttyUSB3", style = "nd28x" }
"#;

fn repo_config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config")
        .join(name)
}

fn lab_env(name: &str) -> Option<String> {
    match name {
        "TRICAL_OPERATOR_TOKEN" => Some(OPERATOR_SECRET.into()),
        "TRICAL_VIEWER_TOKEN" => Some(VIEWER_SECRET.into()),
        _ => None,
    }
}

fn no_env(_: &str) -> Option<String> {
    None
}

fn load_file_with_env(path: &Path, env: &dyn Fn(&str) -> Option<String>) -> Config {
    let text = std::fs::read_to_string(path).unwrap();
    Config::from_toml_str_with_env(&text, path, env)
        .unwrap_or_else(|e| panic!("{} does not load: {e}", path.display()))
}

fn parse(text: &str) -> Result<Config, ConfigError> {
    Config::from_toml_str_with_env(text, Path::new("cfg/lab.toml"), &no_env)
}

fn parse_err(text: &str) -> String {
    match parse(text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_default_sim_config_loads() {
    let path = repo_config("sim.toml");
    let config = Config::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(config.server.listen.to_string(), "127.0.0.1:50051");
    assert!(config.server.tokens.is_empty());
    assert!(!config.requires_insecure_flag());
    assert_eq!(config.stand.kind, StandKind::Manual);
    assert_eq!(config.instruments.voltmeter_mode, VoltmeterMode::ThreeDmm);
    let [x, y, z] = config.instruments.dmms().unwrap();
    assert_eq!(x.port, PortRef::Sim(Role::DmmX));
    assert_eq!(y.port, PortRef::Sim(Role::DmmY));
    assert_eq!(z.port.to_string(), "sim:dmm_z");
    assert_eq!(config.instruments.readout.port, PortRef::Sim(Role::Readout));
    assert_eq!(config.instruments.readout.style, NdStyle::Nd28x);
    let sim = config.sim.as_ref().expect("[sim]");
    assert_eq!(sim.bench.time_scale, 0.003);
    assert_eq!(sim.bench.seed, 1, "the rest comes from sim-bench.toml");
    assert!(sim
        .config_path
        .as_ref()
        .unwrap()
        .ends_with("sim-bench.toml"));
    assert_eq!(
        sim.roles(),
        vec![
            Role::DmmX,
            Role::DmmY,
            Role::DmmZ,
            Role::Readout,
            Role::Chamber
        ]
    );
    let chamber = config
        .instruments
        .chamber
        .as_ref()
        .expect("the simulated chamber");
    assert_eq!(chamber.port, PortRef::Sim(Role::Chamber));
    assert!(chamber.has_block_sensor());
    let repo = std::fs::canonicalize(Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")).unwrap();
    assert_eq!(config.storage.data_dir, repo.join("data"));
    assert_eq!(config.g_mps2(), STANDARD_GRAVITY_MPS2);
    assert_eq!(config.log.format, LogFormat::Human);
}

#[test]
fn the_three_34401a_lab_example_loads() {
    let config = load_file_with_env(
        &repo_config("examples/lab-three-34401a-nd28x.toml"),
        &lab_env,
    );
    assert!(config.sim.is_none());
    assert_eq!(config.stand.kind, StandKind::Manual);
    let roles: Vec<TokenRole> = config.server.tokens.iter().map(|t| t.role).collect();
    assert_eq!(roles, vec![TokenRole::Operator, TokenRole::Viewer]);
    assert_eq!(
        config.server.role_of(OPERATOR_SECRET),
        Some(TokenRole::Operator)
    );
    assert_eq!(
        config.server.role_of(VIEWER_SECRET),
        Some(TokenRole::Viewer)
    );
    assert_eq!(config.server.role_of("guess"), None);
    let [x, y, z] = config.instruments.dmms().unwrap();
    for (dmm, port) in [
        (x, "/dev/ttyUSB0"),
        (y, "/dev/ttyUSB1"),
        (z, "/dev/ttyUSB2"),
    ] {
        assert_eq!(dmm.port, PortRef::Device(port.into()));
        assert_eq!(dmm.settings.framing, Framing::SEVEN_EVEN_TWO);
        assert_eq!(dmm.settings.flow, FlowControl::DtrDsr);
        assert_eq!(dmm.settings.timeout_ms, 2000);
        assert_eq!(dmm.driver.nplc(), 10.0, "[instruments] nplc applies");
    }
    assert_eq!(
        config.instruments.readout.port.device(),
        Some("/dev/ttyUSB3")
    );
    assert_eq!(
        config.site.source,
        GravitySource::Somigliana {
            latitude_deg: 50.45,
            height_m: 180.0
        }
    );
    assert!((config.g_mps2() - somigliana_gravity_mps2(50.45, 180.0)).abs() < 1e-12);
    assert_eq!(config.storage.data_dir, PathBuf::from("/var/lib/trical"));
    assert_eq!(config.log.format, LogFormat::Json);
}

#[test]
fn the_34970a_smc100_example_loads() {
    let config = load_file_with_env(&repo_config("examples/lab-34970a-smc100.toml"), &no_env);
    assert_eq!(config.stand.kind, StandKind::Motorised);
    assert_eq!(config.instruments.voltmeter_mode, VoltmeterMode::Scanner);
    assert!(config.instruments.dmms().is_none());
    let scanner = config.instruments.scanner.as_ref().unwrap();
    assert_eq!(scanner.options.channels, vec![101, 102, 103]);
    assert_eq!(scanner.settings, Scanner34970a::default_settings());
    let stage = config.instruments.stage.as_ref().unwrap();
    assert_eq!(stage.options.address, 1);
    assert_eq!(stage.settings, Smc100::default_settings());
    assert_eq!(config.plan.test_plan().name, "extended");
    assert_eq!(config.plan.test_plan().stops.len(), 81);
    assert_eq!(config.g_mps2(), 9.8107);
    assert_eq!(config.instruments.ports().len(), 4);
    let chamber = config.instruments.chamber.as_ref().unwrap();
    assert!(chamber.has_block_sensor());
    assert_eq!(chamber.set_point_range_c(), (-40.0, 85.0));
    assert_eq!(config.thermal.soak_min_s, 1800.0);
    assert_eq!(config.notify.command, ["/usr/local/bin/trical-notify"]);
    assert_eq!(
        config.metrics.as_ref().unwrap().listen.to_string(),
        "127.0.0.1:9464"
    );
}

#[test]
fn overdrive_limits_are_checked() {
    let config = parse(MINIMAL).unwrap();
    assert!(!config.thermal.overdrive);
    assert_eq!(config.thermal.max_overshoot_c, 10.0);
    let text =
        format!("{MINIMAL}\n[thermal]\noverdrive = true\nblock_min_c = 50.0\nblock_max_c = 40.0\n");
    let line = text
        .lines()
        .position(|l| l.starts_with("block_max_c"))
        .unwrap()
        + 1;
    let err = parse_err(&text);
    assert!(
        err.contains(&format!("cfg/lab.toml:{line}")) && err.contains("must be above block_min_c"),
        "{err}"
    );
    let negative = parse_err(&format!("{MINIMAL}\n[thermal]\nmax_overshoot_c = -1.0\n"));
    assert!(negative.contains("max_overshoot_c = -1"), "{negative}");
}

#[test]
fn the_temperature_resolution_defaults_to_a_tenth_and_is_checked() {
    assert_eq!(
        parse(MINIMAL).unwrap().thermal.temperature_resolution_c,
        0.1
    );
    let fine = parse(&format!(
        "{MINIMAL}
[thermal]
temperature_resolution_c = 0.01
"
    ))
    .unwrap();
    assert_eq!(fine.thermal.temperature_resolution_c, 0.01);
    let text = format!(
        "{MINIMAL}
[thermal]
temperature_resolution_c = -0.1
"
    );
    let line = text
        .lines()
        .position(|l| l.starts_with("temperature_resolution_c"))
        .unwrap()
        + 1;
    let err = parse_err(&text);
    assert!(
        err.contains(&format!("cfg/lab.toml:{line}"))
            && err.contains("temperature_resolution_c = -0.1 must be a temperature step"),
        "{err}"
    );
}

#[test]
fn metrics_are_off_by_default_and_on_loopback_when_the_section_is_present() {
    assert!(parse(MINIMAL).unwrap().metrics.is_none());
    let on = parse(&format!("{MINIMAL}\n[metrics]\n")).unwrap();
    assert_eq!(on.metrics.unwrap().listen.to_string(), "127.0.0.1:9464");
    let text = format!("{MINIMAL}\n[metrics]\nlisten = \"localhost:9464\"\n");
    let line = text.lines().position(|l| l.starts_with("listen")).unwrap() + 1;
    let err = parse_err(&text);
    assert!(
        err.contains(&format!("cfg/lab.toml:{line}"))
            && err.contains("[metrics] listen")
            && err.contains("not an IP:port socket address"),
        "{err}"
    );
    let unknown = parse_err(&format!("{MINIMAL}\n[metrics]\nport = 9464\n"));
    assert!(unknown.contains("port"), "{unknown}");
}

#[test]
fn defaults_fill_every_optional_key() {
    let config = parse(MINIMAL).unwrap();
    assert_eq!(config.server.listen.to_string(), "127.0.0.1:50051");
    assert!(config.server.tls.is_none());
    assert!(!config.server.auth_required());
    assert_eq!(config.site.source, GravitySource::Standard);
    assert_eq!(config.g_mps2(), 9.80665);
    assert_eq!(config.stand, StandConfig::default());
    assert_eq!(config.stand.angle_tolerance_arcsec, 30.0);
    assert_eq!(config.stand.stillness_window_s, 1.0);
    assert_eq!(config.stand.stillness_tolerance_arcsec, 5.0);
    assert_eq!(config.instruments.nplc, 1.0);
    assert_eq!(config.instruments.samples_per_stop, 5);
    let [x, _, _] = config.instruments.dmms().unwrap();
    assert_eq!(x.settings, Dmm34401a::default_settings());
    assert_eq!(x.driver.nplc(), 1.0);
    assert_eq!(config.plan, PlanDefaults::default());
    assert_eq!(config.plan.mountings, vec![Mounting::M1, Mounting::M2]);
    assert_eq!(config.plan.passes, 3);
    assert_eq!(config.plan.settle_s, 2.0);
    assert_eq!(config.plan.max_std_v, 5e-5);
    assert_eq!(config.plan.max_remeasure, 3);
    assert_eq!(config.plan.check_beta_deg, 30.0);
    assert_eq!(config.plan.check_angles, 4);
    assert_eq!(config.plan.test_plan().name, "standard");
    assert_eq!(config.faults.retries, 3);
    assert_eq!(config.faults.backoff_initial_s, 0.5);
    assert_eq!(config.faults.backoff_max_s, 10.0);
    assert_eq!(config.faults.suspend_limit_s, 1800.0);
    assert_eq!(config.faults.backoff(0).as_secs_f64(), 0.5);
    assert_eq!(config.faults.backoff(3).as_secs_f64(), 4.0);
    assert_eq!(config.faults.backoff(30).as_secs_f64(), 10.0);
    assert_eq!(config.log.format, LogFormat::Human);
    assert_eq!(config.log.level, "info");
    assert!(config.sim.is_none());
    assert!(config.storage.data_dir.is_absolute());
    assert!(config.storage.data_dir.ends_with("cfg/data"));
}

#[test]
fn partial_settings_overlay_the_driver_defaults() {
    let text = MINIMAL.replace(
        r#"dmm_x = { port = "/dev/ttyUSB0" }"#,
        r#"dmm_x = { port = "/dev/ttyUSB0", settings = { timeout_ms = 2500 } }"#,
    );
    let config = parse(&text).unwrap();
    let x = config.instruments.dmm_x.as_ref().unwrap();
    assert_eq!(
        x.settings,
        Dmm34401a::default_settings().with_timeout_ms(2500)
    );
}

#[test]
fn relative_data_dir_is_resolved_against_the_config_directory() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("etc");
    std::fs::create_dir(&sub).unwrap();
    let path = sub.join("bench.toml");
    std::fs::write(
        &path,
        format!("[storage]\ndata_dir = \"../var/./runs-data\"\n{MINIMAL}"),
    )
    .unwrap();
    let config = Config::load(&path).unwrap();
    let root = std::fs::canonicalize(dir.path()).unwrap();
    assert_eq!(config.storage.data_dir, root.join("var/runs-data"));
    assert_eq!(
        config.storage.runs_dir(),
        root.join("var/runs-data").join("runs")
    );

    std::fs::write(&path, format!("[storage]\ndata_dir = \"d\"\n{MINIMAL}")).unwrap();
    let config = Config::load(&path).unwrap();
    assert_eq!(
        config.storage.data_dir,
        std::fs::canonicalize(&sub).unwrap().join("d")
    );

    std::fs::write(
        &path,
        format!("[storage]\ndata_dir = \"/srv/x\"\n{MINIMAL}"),
    )
    .unwrap();
    assert_eq!(
        Config::load(&path).unwrap().storage.data_dir,
        PathBuf::from("/srv/x")
    );
}

#[test]
fn g_from_latitude_and_height() {
    let config = parse(&format!(
        "[site]\nlatitude_deg = 50.45\nheight_m = 180.0\n{MINIMAL}"
    ))
    .unwrap();
    let expected = somigliana_gravity_mps2(50.45, 180.0);
    assert_eq!(config.g_mps2(), expected);
    assert!((expected - 9.8104).abs() < 0.001, "{expected}");

    let equator = parse(&format!("[site]\nlatitude_deg = 0.0\n{MINIMAL}")).unwrap();
    assert_eq!(equator.g_mps2(), somigliana_gravity_mps2(0.0, 0.0));

    let given = parse(&format!("[site]\ng_mps2 = 9.81\n{MINIMAL}")).unwrap();
    assert_eq!(given.g_mps2(), 9.81);
    assert_eq!(given.site.source, GravitySource::Given);

    let both = parse_err(&format!(
        "[site]\ng_mps2 = 9.81\nlatitude_deg = 50.0\n{MINIMAL}"
    ));
    assert!(both.starts_with("cfg/lab.toml:"), "{both}");
    assert!(both.contains("not both"), "{both}");

    let out_of_range = parse_err(&format!("[site]\ng_mps2 = 98.1\n{MINIMAL}"));
    assert!(
        out_of_range.starts_with("cfg/lab.toml:2:"),
        "{out_of_range}"
    );
    assert!(
        out_of_range.contains("g_mps2 must be in 9.7..=9.9"),
        "{out_of_range}"
    );

    let bad_latitude = parse_err(&format!("[site]\nlatitude_deg = 95.0\n{MINIMAL}"));
    assert!(bad_latitude.contains("latitude_deg"), "{bad_latitude}");
}

#[test]
fn unknown_key_names_file_line_column_and_key() {
    let text = MINIMAL.replace(
        "voltmeter_mode = \"three-dmm\"\n",
        "voltmeter_mode = \"three-dmm\"\nnplcc = 10\n",
    );
    let message = parse_err(&text);
    assert!(
        message.starts_with(
            "cfg/lab.toml:3:1: unknown field `nplcc`, expected one of `voltmeter_mode`, `nplc`"
        ),
        "{message}"
    );
    assert!(message.contains("(at instruments.nplcc)"), "{message}");

    // Inside an inline table: the column points at the key.
    let text = MINIMAL.replace(
        r#"dmm_y = { port = "/dev/ttyUSB1" }"#,
        r#"dmm_y = { port = "/dev/ttyUSB1", settings = { bauds = 9600 } }"#,
    );
    let message = parse_err(&text);
    let column = "dmm_y = { port = \"/dev/ttyUSB1\", settings = { ".len() + 1;
    assert!(
        message.starts_with(&format!("cfg/lab.toml:4:{column}: unknown field `bauds`")),
        "{message}"
    );
    assert!(
        message.contains("(at instruments.dmm_y.settings.bauds)"),
        "{message}"
    );

    // An unknown section.
    let message = parse_err(&format!("{MINIMAL}[stnad]\nkind = \"manual\"\n"));
    assert!(
        message.starts_with("cfg/lab.toml:7:2: unknown field `stnad`"),
        "{message}"
    );

    // Unknown driver options are refused too.
    let text = MINIMAL.replace(
        r#"dmm_z = { port = "/dev/ttyUSB2" }"#,
        r#"dmm_z = { port = "/dev/ttyUSB2", options = { rnage_v = 10.0 } }"#,
    );
    let message = parse_err(&text);
    assert!(message.contains("unknown field `rnage_v`"), "{message}");
    assert!(message.starts_with("cfg/lab.toml:5:"), "{message}");
}

#[test]
fn wrong_type_names_line_and_expected_type() {
    let text = MINIMAL.replace(
        "voltmeter_mode = \"three-dmm\"\n",
        "voltmeter_mode = \"three-dmm\"\nnplc = \"ten\"\n",
    );
    let message = parse_err(&text);
    assert!(
        message.starts_with("cfg/lab.toml:3:8: invalid type: string \"ten\", expected f64"),
        "{message}"
    );
    assert!(message.contains("(at instruments.nplc)"), "{message}");

    let text = format!("[plan]\npasses = -1\n{MINIMAL}");
    let message = parse_err(&text);
    assert!(message.starts_with("cfg/lab.toml:2:10:"), "{message}");
    assert!(message.contains("expected u32"), "{message}");
    assert!(message.contains("plan.passes"), "{message}");

    let text = MINIMAL.replace("\"three-dmm\"", "\"three_dmm\"");
    let message = parse_err(&text);
    assert!(
        message.contains("unknown variant `three_dmm`, expected `three-dmm` or `scanner`"),
        "{message}"
    );
    assert!(message.starts_with("cfg/lab.toml:2:18:"), "{message}");

    let message = parse_err(&format!(
        "[plan]\nmountings = [\"M1\",\n  \"M4\"]\n{MINIMAL}"
    ));
    assert!(message.starts_with("cfg/lab.toml:3:3:"), "{message}");
    assert!(message.contains("(at plan.mountings)"), "{message}");

    let message = parse_err(&MINIMAL.replace(
        r#"{ port = "/dev/ttyUSB0" }"#,
        r#"{ port = "/dev/ttyUSB0", settings = { framing = "7X2" } }"#,
    ));
    assert!(message.contains("invalid framing"), "{message}");
    assert!(message.starts_with("cfg/lab.toml:3:"), "{message}");

    // A TOML syntax error.
    let message = parse_err(&format!("{MINIMAL}[plan]\npasses = = 3\n"));
    assert!(message.starts_with("cfg/lab.toml:8:"), "{message}");
}

#[test]
fn missing_instrument_for_the_mode_is_named() {
    let no_z = MINIMAL.replace("dmm_z = { port = \"/dev/ttyUSB2\" }\n", "");
    let message = parse_err(&no_z);
    assert_eq!(
        message,
        "cfg/lab.toml:2: [instruments] voltmeter_mode = \"three-dmm\" needs [instruments.dmm_z]"
    );

    let scanner = "[instruments]\nvoltmeter_mode = \"scanner\"\n\
                   readout = { port = \"/dev/ttyUSB3\", style = \"nd28x\" }\n";
    let message = parse_err(scanner);
    assert_eq!(
        message,
        "cfg/lab.toml:2: [instruments] voltmeter_mode = \"scanner\" needs [instruments.scanner]"
    );
    match parse(scanner).unwrap_err() {
        ConfigError::Invalid { field, line, .. } => {
            assert_eq!(field, "instruments.voltmeter_mode");
            assert_eq!(line, Some(2));
        }
        other => panic!("{other:?}"),
    }

    let no_readout = MINIMAL.replace(
        "readout = { port = \"/dev/ttyUSB3\", style = \"nd28x\" }\n",
        "",
    );
    let message = parse_err(&no_readout);
    assert!(message.contains("needs readout"), "{message}");

    let motorised = parse_err(&format!("[stand]\nkind = \"motorised\"\n{MINIMAL}"));
    assert!(
        motorised
            .starts_with("cfg/lab.toml:2: [stand] kind = \"motorised\" needs [instruments.stage]"),
        "{motorised}"
    );

    let stage_on_manual = parse_err(&format!("{MINIMAL}stage = {{ port = \"/dev/ttyUSB4\" }}\n"));
    assert!(
        stage_on_manual.contains("[instruments.stage] is not used with [stand] kind = \"manual\""),
        "{stage_on_manual}"
    );
    assert!(
        stage_on_manual.starts_with("cfg/lab.toml:7:"),
        "{stage_on_manual}"
    );

    let missing_style = parse_err(&MINIMAL.replace(", style = \"nd28x\"", ""));
    assert!(
        missing_style.contains("missing field `style`"),
        "{missing_style}"
    );
    assert!(
        missing_style.contains("instruments.readout"),
        "{missing_style}"
    );

    let without_instruments = parse_err("[stand]\nkind = \"manual\"\n");
    assert_eq!(
        without_instruments,
        "cfg/lab.toml:1:1: missing field `instruments`"
    );
}

#[test]
fn other_semantic_errors_name_the_field() {
    let dup = parse_err(&MINIMAL.replace("/dev/ttyUSB1", "/dev/ttyUSB0"));
    assert!(
        dup.starts_with("cfg/lab.toml:4: [instruments.dmm_y] port = \"/dev/ttyUSB0\" is also the port of [instruments.dmm_x]"),
        "{dup}"
    );

    let nplc_twice = parse_err(&MINIMAL.replace(
        r#"{ port = "/dev/ttyUSB0" }"#,
        r#"{ port = "/dev/ttyUSB0", options = { nplc = 10 } }"#,
    ));
    assert!(
        nplc_twice.contains("set nplc in [instruments]"),
        "{nplc_twice}"
    );

    let one_sample = parse_err(&MINIMAL.replace(
        "voltmeter_mode = \"three-dmm\"\n",
        "voltmeter_mode = \"three-dmm\"\nsamples_per_stop = 1\n",
    ));
    assert!(
        one_sample.starts_with("cfg/lab.toml:3: [instruments] samples_per_stop"),
        "{one_sample}"
    );

    let one_mounting = parse_err(&format!("[plan]\nmountings = [\"M1\"]\n{MINIMAL}"));
    assert!(
        one_mounting.starts_with("cfg/lab.toml:2: [plan] mountings"),
        "{one_mounting}"
    );

    let backoff = parse_err(&format!(
        "[faults]\nbackoff_initial_s = 5.0\nbackoff_max_s = 1.0\n{MINIMAL}"
    ));
    assert!(
        backoff.starts_with("cfg/lab.toml:3: [faults] backoff_max_s"),
        "{backoff}"
    );

    let tolerance = parse_err(&format!("[stand]\nangle_tolerance_arcsec = 0\n{MINIMAL}"));
    assert!(
        tolerance.contains("angle_tolerance_arcsec must be a positive number"),
        "{tolerance}"
    );

    let listen = parse_err(&format!(
        "[server]\nlisten = \"localhost:50051\"\n{MINIMAL}"
    ));
    assert!(
        listen.starts_with("cfg/lab.toml:2: [server] listen"),
        "{listen}"
    );

    let level = parse_err(&format!("[log]\nlevel = \"info,[[[\"\n{MINIMAL}"));
    assert!(level.contains("[log] level"), "{level}");

    let channels = parse_err(
        "[stand]\nkind = \"motorised\"\n[instruments]\nvoltmeter_mode = \"scanner\"\n\
         scanner = { port = \"/dev/a\", options = { channels = [101, 102] } }\n\
         readout = { port = \"/dev/b\", style = \"nd28x\" }\nstage = { port = \"/dev/c\" }\n",
    );
    assert!(channels.contains("must be three channels"), "{channels}");
    assert!(channels.starts_with("cfg/lab.toml:5:"), "{channels}");
}

#[test]
fn tls_cert_without_key_is_refused() {
    let message = parse_err(&format!("[server]\ntls_cert = \"cert.pem\"\n{MINIMAL}"));
    assert!(
        message.starts_with("cfg/lab.toml:2: [server] tls_cert is set but tls_key is not"),
        "{message}"
    );
    let message = parse_err(&format!("[server]\ntls_key = \"key.pem\"\n{MINIMAL}"));
    assert!(
        message.contains("tls_key is set but tls_cert is not"),
        "{message}"
    );
    let message = parse_err(&format!(
        "[server]\ntls_cert = \"nope-cert.pem\"\ntls_key = \"nope-key.pem\"\n{MINIMAL}"
    ));
    assert!(
        message.contains("tls_cert = \"nope-cert.pem\": no such file"),
        "{message}"
    );
}

#[test]
fn missing_token_env_names_the_variable() {
    let text = format!(
        "[[server.tokens]]\nrole = \"operator\"\ntoken = \"{OPERATOR_SECRET}\"\n\
         [[server.tokens]]\nrole = \"viewer\"\ntoken_env = \"TRICAL_TEST_UNSET_VIEWER_TOKEN\"\n{MINIMAL}"
    );
    let error = parse(&text).unwrap_err();
    let message = error.to_string();
    assert!(
        message.contains("TRICAL_TEST_UNSET_VIEWER_TOKEN"),
        "{message}"
    );
    assert!(message.contains("is not set"), "{message}");
    assert!(message.starts_with("cfg/lab.toml:6:"), "{message}");
    assert_eq!(error.field(), Some("server.tokens[1].token_env"));
    assert!(!message.contains(OPERATOR_SECRET));

    let both = parse_err(&format!(
        "[[server.tokens]]\nrole = \"viewer\"\ntoken = \"x\"\ntoken_env = \"Y\"\n{MINIMAL}"
    ));
    assert!(both.contains("exactly one of token or token_env"), "{both}");

    let empty = Config::from_toml_str_with_env(
        &format!("[[server.tokens]]\nrole = \"viewer\"\ntoken_env = \"V\"\n{MINIMAL}"),
        Path::new("cfg/lab.toml"),
        &|_| Some(String::new()),
    )
    .unwrap_err()
    .to_string();
    assert!(
        empty.contains("the environment variable V is empty"),
        "{empty}"
    );

    let bad_role = parse_err(&format!(
        "[[server.tokens]]\nrole = \"admin\"\ntoken = \"{OPERATOR_SECRET}\"\n{MINIMAL}"
    ));
    assert!(bad_role.contains("unknown variant `admin`"), "{bad_role}");
    assert!(!bad_role.contains(OPERATOR_SECRET), "{bad_role}");
}

#[test]
fn non_loopback_without_tls_and_tokens_requires_the_insecure_flag() {
    let open = parse(&format!("[server]\nlisten = \"0.0.0.0:50051\"\n{MINIMAL}")).unwrap();
    assert!(open.requires_insecure_flag());

    let tokens_only = parse(&format!(
        "[server]\nlisten = \"192.168.1.20:50051\"\n[[server.tokens]]\nrole = \"operator\"\n\
         token = \"{OPERATOR_SECRET}\"\n{MINIMAL}"
    ))
    .unwrap();
    assert!(tokens_only.requires_insecure_flag());

    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("cert.pem"), "cert").unwrap();
    std::fs::write(dir.path().join("key.pem"), "key").unwrap();
    let path = dir.path().join("lab.toml");
    let tls_only = format!(
        "[server]\nlisten = \"[::]:50051\"\ntls_cert = \"cert.pem\"\ntls_key = \"key.pem\"\n{MINIMAL}"
    );
    let config = Config::from_toml_str_with_env(&tls_only, &path, &no_env).unwrap();
    assert!(config.requires_insecure_flag());
    let tls = config.server.tls.as_ref().unwrap();
    assert_eq!(
        tls.cert_path,
        std::fs::canonicalize(dir.path()).unwrap().join("cert.pem")
    );

    let secure = tls_only.replace(
        "[instruments]",
        &format!(
            "[[server.tokens]]\nrole = \"viewer\"\ntoken = \"{VIEWER_SECRET}\"\n[instruments]"
        ),
    );
    let config = Config::from_toml_str_with_env(&secure, &path, &no_env).unwrap();
    assert!(!config.requires_insecure_flag());

    for loopback in ["127.0.0.1:50051", "[::1]:50051", "127.0.0.2:9000"] {
        let config = parse(&format!("[server]\nlisten = \"{loopback}\"\n{MINIMAL}")).unwrap();
        assert!(!config.requires_insecure_flag(), "{loopback}");
    }
}

#[test]
fn tokens_never_appear_in_debug_or_snapshot() {
    let text = format!(
        "[[server.tokens]]\nrole = \"operator\"\ntoken_env = \"TRICAL_OPERATOR_TOKEN\"\n\
         [[server.tokens]]\nrole = \"viewer\"\ntoken = \"{VIEWER_SECRET}\"\n{MINIMAL}"
    );
    let config =
        Config::from_toml_str_with_env(&text, Path::new("cfg/lab.toml"), &lab_env).unwrap();
    assert_eq!(config.server.tokens[0].secret(), OPERATOR_SECRET);
    assert_eq!(config.server.tokens[1].secret(), VIEWER_SECRET);

    for shown in [
        format!("{config:?}"),
        format!("{config:#?}"),
        format!("{:?}", config.server),
        format!("{:?}", config.server.tokens),
        config.snapshot_json().to_string(),
        serde_json::to_string_pretty(&config.snapshot_json()).unwrap(),
    ] {
        assert!(!shown.contains(OPERATOR_SECRET), "{shown}");
        assert!(!shown.contains(VIEWER_SECRET), "{shown}");
    }
    assert!(format!("{config:?}").contains("<redacted>"));

    let snapshot = config.snapshot_json();
    let tokens = &snapshot["server"]["tokens"];
    assert_eq!(tokens[0]["role"], "operator");
    assert_eq!(tokens[0]["token_env"], "TRICAL_OPERATOR_TOKEN");
    assert_eq!(tokens[1]["role"], "viewer");
    assert!(tokens[1]["token_env"].is_null());
    assert_eq!(snapshot["instruments"]["dmm_x"]["port"], "/dev/ttyUSB0");
    assert_eq!(snapshot["instruments"]["voltmeter_mode"], "three-dmm");
    assert_eq!(snapshot["stand"]["kind"], "manual");
    assert_eq!(snapshot["site"]["g_mps2"], 9.80665);
}

#[test]
fn sim_port_without_sim_section_is_refused() {
    let text = MINIMAL.replace("/dev/ttyUSB1", "sim:dmm_y");
    let message = parse_err(&text);
    assert_eq!(
        message,
        "cfg/lab.toml:4: [instruments.dmm_y] port = \"sim:dmm_y\" is a simulated port, which \
         needs a [sim] section"
    );
}

#[test]
fn sim_ports_must_exist_on_the_simulated_bench() {
    let dir = tempfile::tempdir().unwrap();
    let bench = dir.path().join("bench.toml");
    std::fs::write(&bench, "[instruments]\nvoltmeters = \"scanner_34970a\"\n").unwrap();
    let path = dir.path().join("daemon.toml");
    let sim_minimal = |body: &str| format!("[sim]\nconfig = \"bench.toml\"\n{body}");

    // The sim has a scanner, not three 34401A.
    let text = sim_minimal(
        &MINIMAL
            .replace("/dev/ttyUSB0", "sim:dmm_x")
            .replace("/dev/ttyUSB3", "sim:readout"),
    );
    let message = Config::from_toml_str_with_env(&text, &path, &no_env)
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("the simulated bench has no dmm_x"),
        "{message}"
    );

    let scanner = sim_minimal("[instruments]\nvoltmeter_mode = \"scanner\"\ntime_scale = 1\n");
    let message = Config::from_toml_str_with_env(&scanner, &path, &no_env)
        .unwrap_err()
        .to_string();
    assert!(message.contains("unknown field `time_scale`"), "{message}");

    let scanner = sim_minimal(
        "[instruments]\nvoltmeter_mode = \"scanner\"\nscanner = { port = \"sim:scanner\" }\n\
         readout = { port = \"sim:readout\", style = \"nd28x\" }\n",
    );
    let config = Config::from_toml_str_with_env(&scanner, &path, &no_env).unwrap();
    assert_eq!(config.sim.as_ref().unwrap().bench.time_scale, 1.0);
    assert!(config.instruments.uses_sim());

    // A simulated port of the wrong kind.
    let wrong = scanner.replace("port = \"sim:readout\"", "port = \"sim:scanner\"");
    let message = Config::from_toml_str_with_env(&wrong, &path, &no_env)
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("is the simulated scanner, not a readout"),
        "{message}"
    );

    // A readout style unlike the sim's.
    let style = scanner.replace("\"nd28x\"", "\"nd1100\"");
    let message = Config::from_toml_str_with_env(&style, &path, &no_env)
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("differs from the simulated readout"),
        "{message}"
    );

    // [sim] with no simulated port.
    let message = parse_err(&format!("[sim]\ntime_scale = 0.5\n{MINIMAL}"));
    assert!(
        message.contains("no [instruments] port is \"sim:<role>\""),
        "{message}"
    );

    // A bad time_scale override.
    let message = Config::from_toml_str_with_env(
        &scanner.replace("[sim]\n", "[sim]\ntime_scale = -1.0\n"),
        &path,
        &no_env,
    )
    .unwrap_err();
    assert_eq!(message.field(), Some("sim.time_scale"));
    assert!(message.to_string().contains("time_scale"), "{message}");
}

#[test]
fn errors_in_the_sim_bench_file_name_that_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bench.toml"),
        "seed = 3\n[block]\nnoise = 1e-6\n",
    )
    .unwrap();
    let text = format!(
        "[sim]\nconfig = \"bench.toml\"\n{}",
        MINIMAL.replace("/dev/ttyUSB3", "sim:readout")
    );
    let path = dir.path().join("daemon.toml");
    let error = Config::from_toml_str_with_env(&text, &path, &no_env).unwrap_err();
    let message = error.to_string();
    assert!(
        message.starts_with(&format!(
            "{}:3:1: unknown field `noise`",
            dir.path().join("bench.toml").display()
        )),
        "{message}"
    );

    let missing =
        Config::from_toml_str_with_env(&text.replace("bench.toml", "absent.toml"), &path, &no_env)
            .unwrap_err()
            .to_string();
    assert!(
        missing.contains("[sim] config = \"absent.toml\": cannot read"),
        "{missing}"
    );
    assert!(missing.contains(":2: "), "{missing}");
}

#[test]
fn load_reports_an_unreadable_file() {
    let error = Config::load(Path::new("/nonexistent/trical.toml")).unwrap_err();
    assert!(matches!(error, ConfigError::Read { .. }));
    assert!(
        error.to_string().contains("/nonexistent/trical.toml"),
        "{error}"
    );
}

#[test]
fn a_chamber_thermal_and_notify_sections_load_and_bad_ones_are_named() {
    let text = format!(
        "{MINIMAL}[instruments.chamber]\ndriver = \"watlow-f4\"\nport = \"/dev/ttyUSB4\"\n\
         options = {{ address = 2, input2_register = 104 }}\n\
         [thermal]\nsoak_band_c = 0.3\nsoak_min_s = 600\n\
         [notify]\ncommand = [\"/usr/local/bin/page-me\", \"--lab\"]\nevents = [\"fault\", \"completed\"]\n"
    );
    let config = parse(&text).unwrap();
    let chamber = config.instruments.chamber.as_ref().unwrap();
    assert_eq!(chamber.port, PortRef::Device("/dev/ttyUSB4".into()));
    assert!(chamber.has_block_sensor());
    assert_eq!(chamber.settings.baud, 9600);
    assert_eq!(config.thermal.soak_band_c, 0.3);
    assert_eq!(config.thermal.soak_min_s, 600.0);
    assert_eq!(config.thermal.soak_limit_s, 14_400.0, "the default");
    assert_eq!(config.notify.command[0], "/usr/local/bin/page-me");
    assert!(config
        .instruments
        .ports()
        .iter()
        .any(|(role, _)| *role == Role::Chamber));

    let message = parse_err(&text.replace("watlow-f4", "watlow-f5"));
    assert!(
        message.starts_with("cfg/lab.toml:8:") && message.contains("driver = \"watlow-f5\""),
        "{message}"
    );
    let message = parse_err(&text.replace("address = 2", "adress = 2"));
    assert!(message.contains("adress"), "{message}");
    let message = parse_err(&text.replace("soak_min_s = 600", "soak_min_s = 60000"));
    assert!(message.contains("soak_limit_s"), "{message}");
    let message = parse_err(&text.replace("\"fault\"", "\"flood\""));
    assert!(
        message.contains("[notify] events") && message.contains("flood"),
        "{message}"
    );
    // A simulated chamber needs a simulated bench that has one.
    let message = parse_err(&text.replace("/dev/ttyUSB4", "sim:chamber"));
    assert!(message.contains("sim:chamber"), "{message}");
}

#[test]
fn bench_and_store_sections_are_checked_with_file_and_line() {
    let bench = parse_err(&format!("[bench]\nid = \"bench a/1\"\n{MINIMAL}"));
    assert!(
        bench.starts_with("cfg/lab.toml:2: [bench] id = \"bench a/1\""),
        "{bench}"
    );

    let url = parse_err(&format!("[store]\nurl = \"mysql://db/lab\"\n{MINIMAL}"));
    assert!(
        url.starts_with("cfg/lab.toml:2: [store] url must be postgres://"),
        "{url}"
    );

    let password = parse_err(&format!(
        "[store]\nurl = \"postgres://trical:hunter2@db:5432/lab\"\n{MINIMAL}"
    ));
    assert!(password.contains("holds a password"), "{password}");
    assert!(
        !password.contains("hunter2"),
        "the password is never shown: {password}"
    );

    let unset = parse_err(&format!(
        "[store]\nurl = \"postgres://trical@db/lab\"\npassword_env = \"TRICAL_PG_PW\"\n{MINIMAL}"
    ));
    assert!(
        unset.starts_with(
            "cfg/lab.toml:3: [store] password_env = \"TRICAL_PG_PW\": the variable is not set"
        ),
        "{unset}"
    );

    let config = Config::from_toml_str_with_env(
        &format!(
            "[bench]\nid = \"bench-b\"\n[store]\nurl = \"postgres://trical@db/lab\"\n\
             password_env = \"TRICAL_PG_PW\"\n{MINIMAL}"
        ),
        Path::new("cfg/lab.toml"),
        &|name| (name == "TRICAL_PG_PW").then(|| "s3cret".to_string()),
    )
    .unwrap();
    assert_eq!(config.bench.id, "bench-b");
    let store = config.store.as_ref().unwrap();
    assert_eq!(store.password.as_ref().unwrap().expose(), "s3cret");
    assert_eq!(store.connect_timeout_s, 3.0);
    let snapshot = config.snapshot_json().to_string();
    assert!(!snapshot.contains("s3cret") && !format!("{config:?}").contains("s3cret"));
    assert_eq!(parse(MINIMAL).unwrap().bench.id, "local");
}

#[test]
fn uncertainty_and_model_load_and_bad_values_are_named_with_file_and_line() {
    // The defaults: the seed's bench, a 1" encoder at 0.36", a 34401A on 10 V; linear model.
    let config = parse(MINIMAL).unwrap();
    let t = config.uncertainty.tolerances(false);
    assert_eq!(
        (
            t.shaft_tilt_arcsec,
            t.phi_zero_arcsec,
            t.bracket_arcsec,
            t.angle_setting_arcsec
        ),
        (5.0, 5.0, 90.0, 10.0)
    );
    assert_eq!(t.voltmeters[2].reading_ppm, 35.0);
    assert_eq!(config.plan.model, trical_solver::ModelKind::Linear);
    // Both lab examples set them.
    let example = load_file_with_env(&repo_config("examples/lab-34970a-smc100.toml"), &lab_env);
    assert_eq!(example.plan.model, trical_solver::ModelKind::Auto);
    assert_eq!(example.uncertainty.encoder_resolution_arcsec, 0.36);

    let text = format!("{MINIMAL}[uncertainty]\nbracket_arcsec = 60\nvoltmeter_reading_ppm = 20\n");
    let config = parse(&text).unwrap();
    assert_eq!(config.uncertainty.tolerances(true).bracket_arcsec, 60.0);
    assert!(config.uncertainty.tolerances(true).shared_voltmeter);
    let message = parse_err(&text.replace("bracket_arcsec = 60", "bracket_arcsec = -60"));
    assert!(
        message.contains("[uncertainty] bracket_arcsec = -60 must be zero or a positive number"),
        "{message}"
    );
    assert!(message.starts_with("cfg/lab.toml:"), "{message}");
    let message = parse_err(&format!("{MINIMAL}[uncertainty]\nvoltmeter_range_v = 0\n"));
    assert!(
        message.contains("voltmeter_range_v = 0 must be a positive range"),
        "{message}"
    );
    let message = parse_err(&format!("{MINIMAL}[uncertainty]\nbraket_arcsec = 60\n"));
    assert!(message.contains("braket_arcsec"), "{message}");
    // A bound can be stated as k sigma of a normal; a k below one is refused by name.
    let normal = format!(
        "{MINIMAL}[uncertainty]\nbracket_distribution = {{ normal_k = 2.0 }}\n\
         voltmeter_distribution = {{ normal_k = 1.96 }}\n"
    );
    let t = parse(&normal).unwrap().uncertainty.tolerances(false);
    use trical_solver::uncertainty::BoundDistribution;
    assert_eq!(t.bracket_distribution, BoundDistribution::NormalK(2.0));
    assert_eq!(t.shaft_tilt_distribution, BoundDistribution::Rectangular);
    assert_eq!(
        t.voltmeters[1].distribution,
        BoundDistribution::NormalK(1.96)
    );
    let message = parse_err(&normal.replace("normal_k = 2.0", "normal_k = 0.5"));
    assert!(
        message.contains("[uncertainty] bracket_distribution = { normal_k = 0.5 }: the bound must be at least one standard deviation"),
        "{message}"
    );
    assert!(message.starts_with("cfg/lab.toml:"), "{message}");
    let message = parse_err(&normal.replace("{ normal_k = 2.0 }", "\"triangular\""));
    assert!(message.contains("triangular"), "{message}");
    let message =
        parse_err(&text.replace("[uncertainty]", "[plan]\nmodel = \"cubic\"\n[uncertainty]"));
    assert!(message.contains("cubic"), "{message}");
}

#[test]
fn the_lan_and_gpib_lab_examples_load() {
    let lan = load_file_with_env(&repo_config("examples/lab-three-34465a-lan.toml"), &lab_env);
    let [x, _, z] = lan.instruments.dmms().unwrap();
    assert_eq!(x.driver.kind().name(), "dmm-34465a");
    assert_eq!(
        x.port,
        PortRef::Device("TCPIP::10.0.10.21::5025::SOCKET".into())
    );
    assert_eq!(z.driver.nplc(), 10.0, "[instruments] nplc applies");
    assert!(x.gpib_adapter.is_none());
    let gpib = load_file_with_env(&repo_config("examples/lab-three-3458a-gpib.toml"), &lab_env);
    let [x, y, _] = gpib.instruments.dmms().unwrap();
    assert_eq!(x.driver.kind().name(), "dmm-3458a");
    assert_eq!(y.port, PortRef::Device("GPIB::23::INSTR".into()));
    let adapter = y.gpib_adapter.as_ref().unwrap();
    assert!(adapter.with_path("/dev/ttyUSB9").starts_with("prologix:"));
    assert_eq!(gpib.uncertainty.voltmeter_reading_ppm, 8.0);
}

#[test]
fn a_voltmeter_table_names_what_is_wrong_with_its_resource() {
    for (line, says) in [
        (
            r#"dmm_x = { kind = "dmm-34465a", resource = "TCPIP::h::99999::SOCKET" }"#,
            "[instruments.dmm_x] resource: resource \"TCPIP::h::99999::SOCKET\": port",
        ),
        (
            r#"dmm_x = { kind = "dmm-3458a", resource = "GPIB::22::INSTR" }"#,
            "needs gpib_adapter",
        ),
        (
            r#"dmm_x = { kind = "dmm-34465a", resource = "TCPIP::h::5025::SOCKET", gpib_adapter = "prologix:/dev/x" }"#,
            "only for a GPIB",
        ),
        (
            r#"dmm_x = { kind = "dmm-9999", port = "/dev/ttyUSB0" }"#,
            "dmm-34465a",
        ),
        (
            r#"dmm_x = { kind = "dmm-34465a", resource = "TCPIP::h::5025::SOCKET", options = { format = "real32" } }"#,
            "options for dmm-34465a",
        ),
        (
            r#"dmm_x = { port = "/dev/ttyUSB0", resource = "TCPIP::h::5025::SOCKET" }"#,
            "both port and resource",
        ),
    ] {
        let text = MINIMAL.replace(r#"dmm_x = { port = "/dev/ttyUSB0" }"#, line);
        let error = parse(&text).unwrap_err().to_string();
        assert!(error.contains(says), "{line}: {error}");
    }
}

#[test]
fn a_web_public_url_that_is_not_http_is_refused_at_its_line() {
    let message = parse_err(&format!(
        "[web]\nlisten = \"127.0.0.1:0\"\npublic_url = \"bench-2.lab:50052\"\n{MINIMAL}"
    ));
    assert!(
        message.starts_with(
            "cfg/lab.toml:3: [web] public_url = \"bench-2.lab:50052\" is not an http:// or https:// URL"
        ),
        "{message}"
    );
}
