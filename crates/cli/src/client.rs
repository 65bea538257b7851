//! Connecting to a running `tricald`: the address, the token and TLS options every operator
//! command shares, the bearer-token interceptor, and the mapping of gRPC errors to exit codes
//! with a hint of what to do next.

use std::path::PathBuf;

use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::{Code, Status};
use trical_proto::v1::bench_client::BenchClient;

use crate::exit::CliError;

/// The default daemon address (the daemon's default listen address).
pub const DEFAULT_ADDR: &str = "127.0.0.1:50051";

/// Where the daemon is and how to authenticate, shared by every operator command.
#[derive(clap::Args, Debug, Clone)]
pub struct ConnectArgs {
    /// The daemon's address: `host:port`, `http://host:port`, or `https://host:port` for TLS.
    #[arg(long, env = "TRICAL_ADDR", default_value = DEFAULT_ADDR, global = true)]
    pub addr: String,
    /// Bearer token, when the daemon has `[server] tokens`.
    #[arg(long, env = "TRICAL_TOKEN", hide_env_values = true, global = true)]
    pub token: Option<String>,
    /// PEM file of the CA (or self-signed certificate) the daemon's TLS certificate is checked
    /// against; implies https.
    #[arg(long, env = "TRICAL_CA_CERT", global = true)]
    pub ca_cert: Option<PathBuf>,
}

/// Adds `authorization: Bearer <token>` to every call when a token is given.
#[derive(Clone)]
pub struct BearerToken(Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>);

impl tonic::service::Interceptor for BearerToken {
    fn call(&mut self, mut request: tonic::Request<()>) -> Result<tonic::Request<()>, Status> {
        if let Some(value) = &self.0 {
            request
                .metadata_mut()
                .insert("authorization", value.clone());
        }
        Ok(request)
    }
}

/// A connected client of the `trical.v1.Bench` service.
pub type Client = BenchClient<InterceptedService<Channel, BearerToken>>;

/// A client and the address it talks to (for error messages).
pub struct Remote {
    /// The gRPC client.
    pub client: Client,
    /// The address as the user gave it.
    pub addr: String,
}

impl Remote {
    /// Connects to the daemon described by `args`.
    pub async fn connect(args: &ConnectArgs) -> Result<Remote, CliError> {
        let tls = args.ca_cert.is_some() || args.addr.starts_with("https://");
        let uri = if args.addr.contains("://") {
            args.addr.clone()
        } else if tls {
            format!("https://{}", args.addr)
        } else {
            format!("http://{}", args.addr)
        };
        let mut endpoint = Endpoint::from_shared(uri.clone())
            .map_err(|e| CliError::Input(format!("--addr {}: not an address ({e})", args.addr)))?
            .connect_timeout(std::time::Duration::from_secs(5))
            .tcp_nodelay(true);
        if tls {
            let mut config = ClientTlsConfig::new();
            if let Some(path) = &args.ca_cert {
                let pem = std::fs::read(path).map_err(|e| {
                    CliError::Input(format!("--ca-cert {}: cannot read ({e})", path.display()))
                })?;
                config = config.ca_certificate(Certificate::from_pem(pem));
            }
            if let Some(host) = endpoint.uri().host() {
                config = config.domain_name(host.to_string());
            }
            endpoint = endpoint
                .tls_config(config)
                .map_err(|e| CliError::Input(format!("TLS set-up for {uri}: {e}")))?;
        }
        let channel = endpoint.connect().await.map_err(|e| {
            CliError::Connect(format!(
                "cannot reach tricald at {}: {} (is tricald running there? start it with \
                 `cargo run --release -p tricald`, or pass --addr / TRICAL_ADDR)",
                args.addr,
                source_chain(&e)
            ))
        })?;
        let token = match &args.token {
            Some(t) => Some(format!("Bearer {t}").parse().map_err(|_| {
                CliError::Input("--token: a token must be printable ASCII".to_string())
            })?),
            None => None,
        };
        Ok(Remote {
            // The daemon keeps every response under 4 MiB; the client accepts up to 16 MiB so
            // an older or other server's larger reply still reads.
            client: BenchClient::with_interceptor(channel, BearerToken(token))
                .max_decoding_message_size(16 * 1024 * 1024),
            addr: args.addr.clone(),
        })
    }

    /// The CLI error for a failed call, with what to do next.
    pub fn error(&self, status: Status) -> CliError {
        status_to_error(&self.addr, status)
    }
}

/// Maps a gRPC status to the CLI error (and so the exit code) it stands for.
pub fn status_to_error(addr: &str, status: Status) -> CliError {
    let message = status.message().to_string();
    match status.code() {
        Code::Unauthenticated => CliError::Auth(format!(
            "tricald at {addr} refused the call: {message} (pass --token or set TRICAL_TOKEN)"
        )),
        Code::PermissionDenied => CliError::Auth(format!(
            "tricald at {addr} refused the call: {message} (this needs an operator token)"
        )),
        Code::NotFound => CliError::NotFound(format!("{message} (list runs with `trical runs`)")),
        Code::InvalidArgument => CliError::Input(format!("tricald refused the request: {message}")),
        Code::FailedPrecondition => CliError::Conflict(format!("tricald: {message}")),
        Code::Unavailable => CliError::Connect(format!(
            "lost the connection to tricald at {addr}: {message} (is it still running?)"
        )),
        _ => CliError::Internal(format!("tricald at {addr}: {:?}: {message}", status.code())),
    }
}

/// An error and its sources, joined: tonic's transport errors say little at the top level.
fn source_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}
