//! Starting and stopping the daemon: configuration to parts (see [`crate::bench::wiring`]), the journal
//! and the daemon core, and the gRPC server (`trical.v1.Bench`, `grpc.health.v1.Health`, server
//! reflection) on the configured address, with TLS when configured; the browser console (see
//! [`crate::api::web`]) when `[web]` is configured; and `/metrics` when `[metrics]` is.

use std::net::SocketAddr;
use std::sync::Arc;

use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tonic::transport::{Identity, Server, ServerTlsConfig};
use trical_journal::Journal;
use trical_proto::v1::bench_server::BenchServer;
use trical_sim::RunningBench;

use crate::api::daemon::{Daemon, PlanDefaults};
use crate::api::service::BenchService;
use crate::config::Config;

/// How long a stop waits for open calls and streams before cutting them.
const SHUTDOWN_GRACE: std::time::Duration = std::time::Duration::from_secs(2);

/// Why the daemon could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Listening beyond loopback without TLS and tokens needs `--insecure`.
    #[error("refusing to listen on {0} without TLS and tokens: configure [server] tls_cert, tls_key and tokens, or start with --insecure")]
    Insecure(SocketAddr),
    /// A part could not be made.
    #[error("{0}")]
    Setup(String),
    /// The address could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
}

/// Checks that the data directory takes a write (a disk remounted read-only, a full one, a
/// directory of another user), naming the path and the OS error.
fn writable(data_dir: &std::path::Path) -> Result<(), ServeError> {
    let probe = data_dir.join(".tricald-write-check");
    let written = std::fs::create_dir_all(data_dir)
        .and_then(|()| std::fs::write(&probe, b"ok\n"))
        .and_then(|()| std::fs::File::open(&probe)?.sync_all())
        .map_err(|source| trical_journal::JournalError::Io {
            path: probe.clone(),
            source,
        });
    let _ = std::fs::remove_file(&probe);
    written.map_err(|e| {
        ServeError::Setup(format!(
            "the data directory {} cannot be written ({}): check [storage] data_dir and the disk",
            data_dir.display(),
            crate::run::handle::host_fault_reason(&e)
        ))
    })
}

/// Options of a start beyond the configuration.
#[derive(Default)]
pub struct StartOptions {
    /// Allow a non-loopback address without TLS and tokens.
    pub insecure: bool,
    /// A simulated bench made by the caller (tests); else `[sim]` starts one.
    pub sim: Option<Arc<RunningBench>>,
    /// Listen here instead of the configured address (tests: `127.0.0.1:0`).
    pub listen: Option<SocketAddr>,
    /// Serve the browser console here whether `[web]` is configured or not (tests:
    /// `127.0.0.1:0`).
    pub web_listen: Option<SocketAddr>,
    /// Let the simulated operator turn the simulated head and remount the block when prompted
    /// (always on when `[sim]` starts the bench; tests that play the operator leave it off).
    pub sim_operator: bool,
}

/// A started daemon.
pub struct RunningDaemon {
    /// The bound address.
    pub addr: SocketAddr,
    /// The core.
    pub daemon: Arc<Daemon>,
    /// The simulated bench, when there is one.
    pub sim: Option<Arc<RunningBench>>,
    /// Where `/metrics` is served, when `[metrics]` is configured.
    pub metrics_addr: Option<SocketAddr>,
    /// The browser console's URL (`http://127.0.0.1:50052/`), when it is served.
    pub web_url: Option<String>,
    metrics_task: Option<JoinHandle<()>>,
    web_task: Option<JoinHandle<Result<(), tonic::transport::Error>>>,
    stop: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<Result<(), tonic::transport::Error>>>,
}

impl RunningDaemon {
    /// Stops serving, leaves active runs PAUSED (interrupted) at a consistent point, and
    /// waits.
    pub async fn shutdown(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(metrics) = self.metrics_task.take() {
            metrics.abort();
        }
        if let Some(web) = self.web_task.take() {
            web.abort();
        }
        if let Some(mut task) = self.task.take() {
            // Graceful: in-flight calls finish; endless streams (WatchBench) are cut after a
            // grace period.
            if tokio::time::timeout(SHUTDOWN_GRACE, &mut task)
                .await
                .is_err()
            {
                task.abort();
            }
        }
        let daemon = Arc::clone(&self.daemon);
        let _ = tokio::task::spawn_blocking(move || daemon.shutdown()).await;
    }
}

/// Starts the daemon of `config` on the current tokio runtime.
pub async fn start(config: &Config, options: StartOptions) -> Result<RunningDaemon, ServeError> {
    let listen = options.listen.unwrap_or(config.server.listen);
    if config.requires_insecure_flag() && !options.insecure && options.listen.is_none() {
        let exposed = match &config.web {
            Some(web) if listen.ip().is_loopback() => web.listen,
            _ => listen,
        };
        return Err(ServeError::Insecure(exposed));
    }
    let (sim, sim_operator) = match options.sim {
        Some(sim) => (Some(sim), options.sim_operator),
        None => (
            crate::bench::wiring::start_sim(config)
                .map_err(|e| ServeError::Setup(e.to_string()))?,
            true,
        ),
    };
    let hook: Option<Arc<dyn crate::bench::operator::PromptHook>> = match (&sim, sim_operator) {
        (Some(bench), true) => Some(Arc::new(crate::bench::operator::SimOperator::new(
            Arc::clone(bench),
        ))),
        _ => None,
    };
    let hardware = Arc::new(
        crate::bench::wiring::hardware(config, sim.as_deref())
            .map_err(|e| ServeError::Setup(e.to_string()))?,
    );
    crate::bench::hardware::open_in_background(&hardware);
    writable(&config.storage.data_dir)?;
    let journal =
        Journal::open(&config.storage.data_dir).map_err(|e| ServeError::Setup(e.to_string()))?;
    let daemon = Daemon::open(
        journal,
        &config.bench.id,
        hardware,
        crate::run::settings::engine_settings(config),
        PlanDefaults {
            passes: config.plan.passes,
            check_angles_deg: config.plan.check_angles_deg(),
            model: config.plan.model,
        },
        config.snapshot_json(),
        hook,
    )
    .map_err(|e| ServeError::Setup(e.to_string()))?;
    if let Some(sim) = &sim {
        daemon.set_time_scale(sim.config().time_scale);
    }
    if let Some(notifier) = crate::ops::notify::Notifier::start(&config.notify) {
        daemon.set_notifier(notifier);
    }
    if let Some(store) = &config.store {
        daemon.share_with(
            &store.url,
            store.password.as_ref().map(|p| p.expose().to_string()),
            store.ca_cert.clone(),
            std::time::Duration::from_secs_f64(store.connect_timeout_s),
        );
    }
    let daemon = Arc::new(daemon);
    let service = BenchService::new(Arc::clone(&daemon), crate::api::auth::tokens(config));

    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<BenchServer<BenchService>>().await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(trical_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| ServeError::Setup(format!("server reflection: {e}")))?;

    let tls = tls_config(config)?;
    let bench = BenchServer::new(service)
        // On purpose: requests are small (the largest is a StartRun with a custom plan), and
        // every response is kept under the clients' usual 4 MiB (pages are cut short).
        .max_decoding_message_size(crate::common::limits::MAX_REQUEST_BYTES)
        .max_encoding_message_size(4 * 1024 * 1024);
    let mut builder = Server::builder().layer(tower::util::MapResponseLayer::new(
        crate::api::request_size::resource_exhausted,
    ));
    if let Some(tls) = &tls {
        builder = builder
            .tls_config(tls.clone())
            .map_err(|e| ServeError::Setup(format!("TLS: {e}")))?;
    }
    let listener = bind(listen).await?;
    let addr = local_addr(&listener, listen)?;
    let (web_url, web_task) = match options.web_listen.or(config.web.as_ref().map(|w| w.listen)) {
        Some(web_listen) => {
            let (url, task) = serve_console(web_listen, bench.clone(), tls.clone()).await?;
            (Some(url), Some(task))
        }
        None => (None, None),
    };
    let public_url = config.web.as_ref().and_then(|w| w.public_url.clone());
    if let Some(url) = public_url.or_else(|| web_url.clone()) {
        daemon.set_console_url(url);
    }
    crate::api::daemon::report_to_lab_periodically(&daemon);
    let (metrics_addr, metrics_task) = match &config.metrics {
        Some(metrics) => {
            let bound = crate::ops::metrics::bind(metrics.listen)
                .await
                .map_err(|source| ServeError::Bind {
                    addr: metrics.listen,
                    source,
                })?;
            let bound_addr = bound.local_addr().map_err(|source| ServeError::Bind {
                addr: metrics.listen,
                source,
            })?;
            tracing::info!(addr = %bound_addr, "metrics at http://{bound_addr}/metrics");
            let weak = Arc::downgrade(&daemon);
            let render: crate::ops::metrics::Render =
                Arc::new(move || weak.upgrade().map(|d| d.render_metrics()));
            let task = tokio::spawn(crate::ops::metrics::serve(bound, render));
            (Some(bound_addr), Some(task))
        }
        None => (None, None),
    };
    let (stop, stopped) = oneshot::channel::<()>();
    let router = builder
        .add_service(health_service)
        .add_service(reflection)
        .add_service(bench);
    let task = tokio::spawn(
        router.serve_with_incoming_shutdown(no_delay(listener), async {
            let _ = stopped.await;
        }),
    );
    tracing::info!(%addr, "tricald listening");
    Ok(RunningDaemon {
        addr,
        daemon,
        sim,
        metrics_addr,
        web_url,
        metrics_task,
        web_task,
        stop: Some(stop),
        task: Some(task),
    })
}

/// The TLS configuration of `[server]`, when its certificate and key are configured.
fn tls_config(config: &Config) -> Result<Option<ServerTlsConfig>, ServeError> {
    let Some(tls) = &config.server.tls else {
        return Ok(None);
    };
    let read = |p: &std::path::Path| {
        std::fs::read(p).map_err(|e| ServeError::Setup(format!("cannot read {}: {e}", p.display())))
    };
    let identity = Identity::from_pem(read(&tls.cert_path)?, read(&tls.key_path)?);
    Ok(Some(ServerTlsConfig::new().identity(identity)))
}

async fn bind(addr: SocketAddr) -> Result<tokio::net::TcpListener, ServeError> {
    tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|source| ServeError::Bind { addr, source })
}

fn local_addr(
    listener: &tokio::net::TcpListener,
    asked: SocketAddr,
) -> Result<SocketAddr, ServeError> {
    listener.local_addr().map_err(|source| ServeError::Bind {
        addr: asked,
        source,
    })
}

/// The listener's connections with TCP_NODELAY: a prompt's answer and the events after it are
/// small writes that Nagle's algorithm would hold back by tens of milliseconds.
fn no_delay(
    listener: tokio::net::TcpListener,
) -> impl tokio_stream::Stream<Item = std::io::Result<tokio::net::TcpStream>> {
    tokio_stream::StreamExt::map(
        tokio_stream::wrappers::TcpListenerStream::new(listener),
        |conn| {
            if let Ok(stream) = &conn {
                let _ = stream.set_nodelay(true);
            }
            conn
        },
    )
}

/// Serves the browser console and `bench` over gRPC-Web on `listen` (HTTP/1.1 and HTTP/2; TLS
/// as `[server]`); returns the console's URL and the serving task.
async fn serve_console(
    listen: SocketAddr,
    bench: BenchServer<BenchService>,
    tls: Option<ServerTlsConfig>,
) -> Result<(String, JoinHandle<Result<(), tonic::transport::Error>>), ServeError> {
    let scheme = if tls.is_some() {
        crate::api::web::Scheme::Https
    } else {
        crate::api::web::Scheme::Http
    };
    let mut builder =
        Server::builder()
            .accept_http1(true)
            .layer(tower::util::MapResponseLayer::new(
                crate::api::request_size::resource_exhausted,
            ));
    if let Some(tls) = tls {
        builder = builder
            .tls_config(tls)
            .map_err(|e| ServeError::Setup(format!("TLS of the console: {e}")))?;
    }
    let listener = bind(listen).await?;
    let addr = local_addr(&listener, listen)?;
    let url = match scheme {
        crate::api::web::Scheme::Http => format!("http://{addr}/"),
        crate::api::web::Scheme::Https => format!("https://{addr}/"),
    };
    let routes = tonic::service::Routes::from(crate::api::web::app(bench, scheme));
    let task = tokio::spawn(
        builder
            .add_routes(routes)
            .serve_with_incoming(no_delay(listener)),
    );
    tracing::info!(%url, "the console at {url}");
    Ok((url, task))
}
