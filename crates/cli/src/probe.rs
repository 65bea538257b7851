//! `trical probe`: open one instrument, run its driver's real set-up, print its identity and
//! a few readings. The quickest check that a port, its settings and the instrument agree.
//!
//! ```text
//! trical probe KIND --port PATH [--baud N] [--framing 7E2|8N1|...]
//!              [--flow none|rts-cts|dtr-dsr|xon-xoff] [--count N] [--timeout-ms N] [--json]
//!              [--trace]
//! trical probe KIND --resource VISA-NAME [--gpib-adapter prologix:PORT] [--count N] ...
//! ```
//!
//! `--resource` takes a VISA resource name: `TCPIP::HOST::5025::SOCKET` (raw socket),
//! `TCPIP::HOST::inst0::INSTR` (VXI-11), `GPIB::22::INSTR` (with `--gpib-adapter
//! prologix:/dev/ttyUSB0` or `ar488:...`), or a serial path.
//!
//! With `--trace`, every chunk of bytes sent and received is printed to stderr with a UTC
//! timestamp, as text and in hex (the instruments crate's wire trace, target `trical_wire`).
//!
//! Readings are volts for the voltmeter and the scanner (one value per channel), degrees for
//! the readouts and for the stage's position, degrees Celsius for a chamber's process value. With `--json`, exactly one object:
//! `{"kind": ..., "port": ..., "identity": string or null, "readings": [numbers]}` (and
//! `"gpib_adapter"` for a GPIB resource; `port` is the resource name when one was given).
//! Any instrument failure (no such port, timeout, wrong identity, instrument error) exits
//! with code 5 and a message naming the port.

use trical_instruments::{FlowControl, Framing, InstrumentKind};

use crate::exit::CliError;

/// Arguments of `trical probe`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The instrument: dmm-34401a, dmm-34465a, dmm-3458a, scanner-34970a, readout-nd28x,
    /// readout-nd1100, stage-smc100, chamber-watlow-f4 or chamber-ascii.
    #[arg(required_unless_present = "discover")]
    pub kind: Option<InstrumentKind>,
    /// The serial port's path, e.g. /dev/ttyUSB0.
    #[arg(
        long,
        required_unless_present_any = ["resource", "discover"],
        conflicts_with = "resource"
    )]
    pub port: Option<String>,
    /// Find LAN instruments on a subnet (10.0.10.0/24, or one address): a VXI-11 portmapper
    /// query to each address over UDP, then *IDN?; prints each one's resource names.
    #[arg(long, value_name = "SUBNET", conflicts_with_all = ["port", "resource", "kind"])]
    pub discover: Option<String>,
    /// A VISA resource name: TCPIP::HOST::5025::SOCKET, TCPIP::HOST::inst0::INSTR,
    /// GPIB::22::INSTR (with --gpib-adapter), or a serial path.
    #[arg(long)]
    pub resource: Option<String>,
    /// The GPIB adapter of a GPIB resource: prologix:/dev/ttyUSB0 or ar488:/dev/ttyACM0.
    #[arg(long, requires = "resource")]
    pub gpib_adapter: Option<String>,
    /// Baud rate (default: the kind's, e.g. 9600 for the 34401A).
    #[arg(long)]
    pub baud: Option<u32>,
    /// Character framing such as 8N1 or 7E2 (default: the kind's).
    #[arg(long)]
    pub framing: Option<Framing>,
    /// Flow control: none, rts-cts, dtr-dsr or xon-xoff (default: the kind's).
    #[arg(long)]
    pub flow: Option<FlowControl>,
    /// Number of readings to take.
    #[arg(long, default_value_t = 1)]
    pub count: usize,
    /// Timeout of every reply, in milliseconds (default 1000).
    #[arg(long)]
    pub timeout_ms: Option<u64>,
    /// Print exactly one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Print every byte sent and received (timestamp, text and hex) to stderr.
    #[arg(long)]
    pub trace: bool,
}

/// Prints the wire trace to stderr: one line per chunk sent or received.
fn start_wire_trace() {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::new(format!(
            "{}=trace",
            trical_instruments::transport::WIRE
        )))
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_target(false)
        .try_init();
}

/// `trical probe --discover SUBNET`: the LAN instruments that answer, one per line (or a
/// JSON array of `{host, resource, socket_resource, identity}`).
fn discover(subnet: &str, timeout_ms: Option<u64>, json: bool) -> Result<(), CliError> {
    let targets = trical_instruments::discover::addresses(subnet).map_err(CliError::Input)?;
    let port = std::env::var("TRICAL_PORTMAPPER_PORT")
        .ok()
        .and_then(|p| p.parse().ok())
        .unwrap_or(trical_instruments::vxi11::PORTMAPPER_PORT);
    let timeout = std::time::Duration::from_millis(timeout_ms.unwrap_or(1000));
    let found = trical_instruments::discover::discover(&targets, port, timeout)
        .map_err(|e| CliError::Instrument(format!("searching {subnet}: {e}")))?;
    if json {
        println!("{}", serde_json::to_string(&found).unwrap_or_default());
        return Ok(());
    }
    if found.is_empty() {
        println!("no VXI-11 instrument answered on {subnet}");
    }
    for instrument in &found {
        println!(
            "{}  {}{}",
            instrument.resource,
            instrument
                .identity
                .as_deref()
                .unwrap_or("(no *IDN? answer)"),
            instrument
                .socket_resource
                .as_ref()
                .map(|s| format!("  (also {s})"))
                .unwrap_or_default()
        );
    }
    Ok(())
}

/// Runs `trical probe`.
pub fn run(args: Args) -> Result<(), CliError> {
    if args.trace {
        start_wire_trace();
    }
    if let Some(subnet) = &args.discover {
        return discover(subnet, args.timeout_ms, args.json);
    }
    let kind = args
        .kind
        .ok_or_else(|| CliError::Input("give an instrument kind or --discover".into()))?;
    let mut settings = kind.default_settings();
    if let Some(baud) = args.baud {
        settings.baud = baud;
    }
    if let Some(framing) = args.framing {
        settings.framing = framing;
    }
    if let Some(flow) = args.flow {
        settings.flow = flow;
    }
    if let Some(timeout_ms) = args.timeout_ms {
        settings.timeout_ms = timeout_ms;
    }
    settings.gpib_adapter = args.gpib_adapter.clone();
    let port = args
        .resource
        .clone()
        .or_else(|| args.port.clone())
        .unwrap_or_default();
    let instrument_error = |e: trical_instruments::Error| CliError::Instrument(e.to_string());
    let mut instrument = kind
        .open(&port, settings.clone())
        .map_err(instrument_error)?;
    let identity = instrument.instrument().identity().map(str::to_owned);
    if !args.json {
        match (&args.resource, &settings.gpib_adapter) {
            (Some(resource), Some(adapter)) => {
                println!("{} on {resource} via {adapter}", kind)
            }
            (Some(resource), None) => println!("{} on {resource}", kind),
            _ => println!(
                "{} on {port} ({} {} {})",
                kind, settings.baud, settings.framing, settings.flow
            ),
        }
        println!(
            "identity: {}",
            identity.as_deref().unwrap_or("(none reported)")
        );
    }
    let unit = match kind {
        InstrumentKind::Dmm34401a
        | InstrumentKind::Dmm34465a
        | InstrumentKind::Dmm3458a
        | InstrumentKind::Scanner34970a => "V",
        InstrumentKind::ChamberWatlowF4 | InstrumentKind::ChamberAscii => "C",
        _ => "deg",
    };
    let mut readings = Vec::new();
    for n in 1..=args.count {
        let values = instrument.read().map_err(instrument_error)?;
        if !args.json {
            let shown: Vec<String> = values.iter().map(|v| format!("{v:+.9} {unit}")).collect();
            println!("reading {n}: {}", shown.join(", "));
        }
        readings.extend(values);
    }
    if args.json {
        let mut object = serde_json::json!({
            "kind": kind.name(),
            "port": port,
            "identity": identity,
            "readings": readings,
        });
        if let (Some(adapter), Some(map)) = (&settings.gpib_adapter, object.as_object_mut()) {
            map.insert("gpib_adapter".into(), adapter.clone().into());
        }
        println!("{object}");
    }
    Ok(())
}
