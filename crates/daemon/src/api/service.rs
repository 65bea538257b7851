//! The gRPC service `trical.v1.Bench`: authentication and argument checks, then the
//! [`Daemon`]'s calls; streams for run events, bench samples and exports.

use std::pin::Pin;
use std::sync::Arc;
use std::task::{ready, Context, Poll};
use std::time::Duration;

use tokio::sync::mpsc;
use tokio_stream::wrappers::errors::BroadcastStreamRecvError;
use tokio_stream::wrappers::{BroadcastStream, ReceiverStream};
use tokio_stream::Stream;
use tonic::{Request, Response, Status};
use trical_journal::RunState;
use trical_proto::v1 as pb;
use trical_proto::v1::bench_server::Bench;

use crate::api::auth::{Access, Tokens};
use crate::api::daemon::Daemon;
use crate::common::ApiError;

/// A boxed server stream.
pub type ServerStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send>>;

/// Bytes per `ExportReadings` chunk.
const CHUNK_BYTES: usize = 64 * 1024;

impl From<ApiError> for Status {
    fn from(e: ApiError) -> Self {
        match e {
            ApiError::NotFound(m) => Status::not_found(m),
            ApiError::InvalidArgument { field, message } => {
                Status::invalid_argument(format!("{field}: {message}"))
            }
            ApiError::FailedPrecondition(m) => Status::failed_precondition(m),
            ApiError::Internal(m) => Status::internal(m),
            ApiError::Unavailable(m) => Status::unavailable(m),
        }
    }
}

/// The service.
#[derive(Clone)]
pub struct BenchService {
    daemon: Arc<Daemon>,
    tokens: Arc<Tokens>,
}

impl BenchService {
    /// The service over `daemon`, checking `tokens`.
    pub fn new(daemon: Arc<Daemon>, tokens: Tokens) -> Self {
        BenchService {
            daemon,
            tokens: Arc::new(tokens),
        }
    }

    /// Runs a blocking daemon call off the async threads.
    async fn blocking<T: Send + 'static>(
        &self,
        f: impl FnOnce(&Daemon) -> Result<T, ApiError> + Send + 'static,
    ) -> Result<T, Status> {
        let daemon = Arc::clone(&self.daemon);
        tokio::task::spawn_blocking(move || f(&daemon))
            .await
            .map_err(|e| Status::internal(format!("the call failed: {e}")))?
            .map_err(Status::from)
    }
}

fn terminal_state_change(event: &pb::RunEvent) -> bool {
    match &event.kind {
        Some(pb::run_event::Kind::StateChanged(s)) => pb::RunState::try_from(*s)
            .ok()
            .and_then(crate::run::convert::state_from_pb)
            .is_some_and(RunState::is_terminal),
        _ => false,
    }
}

/// A `WatchRun` stream: the history after `after_seq`, then live events straight from the event
/// log's broadcast (no task or channel per watcher; events that arrive together go out
/// together), until a terminal state change, a lag, or the client going away.
struct WatchStream {
    history: std::vec::IntoIter<Arc<pb::RunEvent>>,
    /// `None` when the run had ended before the watch: the history is all there is.
    live: Option<BroadcastStream<Arc<pb::RunEvent>>>,
    /// The live-only `stop_approach` events, when asked for (`WatchRunRequest.approach`): sent
    /// as they come, seq 0, not counted in `last`; a lag only loses points.
    approach: Option<BroadcastStream<Arc<pb::RunEvent>>>,
    /// The last number sent.
    last: u64,
    done: bool,
    /// The watched run, held in memory while it is watched (so a paused run that is resumed
    /// goes on in this same handle, whose events this stream receives).
    _run: Arc<crate::run::handle::RunHandle>,
}

impl WatchStream {
    fn deliver(&mut self, event: Arc<pb::RunEvent>) -> Poll<Option<Result<pb::RunEvent, Status>>> {
        self.last = event.seq;
        // A terminal state is final: the run has ended (its engine may still be finishing;
        // the event will not come again live).
        self.done = terminal_state_change(&event);
        Poll::Ready(Some(Ok(Arc::unwrap_or_clone(event))))
    }
}

impl Stream for WatchStream {
    type Item = Result<pb::RunEvent, Status>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        let this = &mut *self;
        if this.done {
            return Poll::Ready(None);
        }
        if let Some(event) = this.history.next() {
            return this.deliver(event);
        }
        loop {
            if let Some(approach) = this.approach.as_mut() {
                match Pin::new(approach).poll_next(cx) {
                    Poll::Ready(Some(Ok(event))) => {
                        return Poll::Ready(Some(Ok(Arc::unwrap_or_clone(event))))
                    }
                    Poll::Ready(Some(Err(BroadcastStreamRecvError::Lagged(_)))) => continue,
                    Poll::Ready(None) => this.approach = None,
                    Poll::Pending => {}
                }
            }
            let next = match this.live.as_mut() {
                Some(live) => ready!(Pin::new(live).poll_next(cx)),
                None => None,
            };
            match next {
                Some(Ok(event)) if event.seq <= this.last => {}
                Some(Ok(event)) => return this.deliver(event),
                Some(Err(BroadcastStreamRecvError::Lagged(n))) => {
                    this.done = true;
                    return Poll::Ready(Some(Err(Status::resource_exhausted(format!(
                        "this watcher fell {n} events behind the run; reconnect with after_seq = {}",
                        this.last
                    )))));
                }
                None => {
                    this.done = true;
                    return Poll::Ready(None);
                }
            }
        }
    }
}

#[tonic::async_trait]
impl Bench for BenchService {
    async fn get_bench(
        &self,
        request: Request<pb::GetBenchRequest>,
    ) -> Result<Response<pb::BenchInfo>, Status> {
        let role = self.tokens.check(&request, Access::Read)?;
        let mut info = self.blocking(|d| Ok(d.bench_info())).await?;
        info.caller_role = role.name().to_string();
        info.tokens_required = self.tokens.enabled();
        Ok(Response::new(info))
    }

    async fn get_lab(
        &self,
        request: Request<pb::GetLabRequest>,
    ) -> Result<Response<pb::Lab>, Status> {
        self.tokens.check(&request, Access::Read)?;
        Ok(Response::new(self.blocking(|d| Ok(d.lab())).await?))
    }

    async fn start_run(
        &self,
        request: Request<pb::StartRunRequest>,
    ) -> Result<Response<pb::Run>, Status> {
        self.tokens.check(&request, Access::Write)?;
        let body = request.into_inner();
        Ok(Response::new(
            self.blocking(move |d| d.start_run(&body)).await?,
        ))
    }

    async fn list_runs(
        &self,
        request: Request<pb::ListRunsRequest>,
    ) -> Result<Response<pb::ListRunsResponse>, Status> {
        self.tokens.check(&request, Access::Read)?;
        let body = request.into_inner();
        let state = pb::RunState::try_from(body.state).map_err(|_| {
            Status::invalid_argument(format!("state: {} is not a RunState", body.state))
        })?;
        let state = crate::run::convert::state_from_pb(state);
        Ok(Response::new(
            self.blocking(move |d| d.list_runs(&body, state)).await?,
        ))
    }

    async fn get_unit_history(
        &self,
        request: Request<pb::GetUnitHistoryRequest>,
    ) -> Result<Response<pb::UnitHistory>, Status> {
        self.tokens.check(&request, Access::Read)?;
        let body = request.into_inner();
        Ok(Response::new(
            self.blocking(move |d| d.unit_history(&body.unit_serial, body.limit))
                .await?,
        ))
    }

    async fn compare_unit(
        &self,
        request: Request<pb::CompareUnitRequest>,
    ) -> Result<Response<pb::UnitComparison>, Status> {
        self.tokens.check(&request, Access::Read)?;
        let body = request.into_inner();
        Ok(Response::new(
            self.blocking(move |d| d.compare_unit(&body)).await?,
        ))
    }

    async fn get_run(
        &self,
        request: Request<pb::GetRunRequest>,
    ) -> Result<Response<pb::Run>, Status> {
        self.tokens.check(&request, Access::Read)?;
        let id = request.into_inner().run_id;
        Ok(Response::new(self.blocking(move |d| d.get_run(&id)).await?))
    }

    type WatchRunStream = ServerStream<pb::RunEvent>;

    async fn watch_run(
        &self,
        request: Request<pb::WatchRunRequest>,
    ) -> Result<Response<Self::WatchRunStream>, Status> {
        self.tokens.check(&request, Access::Read)?;
        let body = request.into_inner();
        let id = body.run_id.clone();
        let run = self.blocking(move |d| d.run(&id)).await?;
        // Ended before the watch: every event of the run is in the history.
        let ended = run.state().is_terminal() && !run.has_engine();
        let approach =
            (body.approach && !ended).then(|| BroadcastStream::new(run.approach.subscribe()));
        let (history, live) = run.events.watch(body.after_seq);
        Ok(Response::new(Box::pin(WatchStream {
            history: history.into_iter(),
            live: (!ended).then(|| BroadcastStream::new(live)),
            approach,
            last: body.after_seq,
            done: false,
            _run: run,
        })))
    }

    type WatchBenchStream = ServerStream<pb::BenchSample>;

    async fn watch_bench(
        &self,
        request: Request<pb::WatchBenchRequest>,
    ) -> Result<Response<Self::WatchBenchStream>, Status> {
        self.tokens.check(&request, Access::Read)?;
        let rate = request.into_inner().rate_hz;
        let rate = if rate == 0.0 { 2.0 } else { rate };
        if !(0.1..=20.0).contains(&rate) {
            return Err(Status::invalid_argument(format!(
                "rate_hz: {rate} is not within 0.1..20"
            )));
        }
        let (tx, rx) = mpsc::channel(16);
        let daemon = Arc::clone(&self.daemon);
        tokio::spawn(async move {
            let mut ticks = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
            loop {
                ticks.tick().await;
                let daemon = Arc::clone(&daemon);
                let sample =
                    tokio::task::spawn_blocking(move || crate::api::live::bench_sample(&daemon))
                        .await;
                let Ok(sample) = sample else { return };
                if tx.send(Ok(sample)).await.is_err() {
                    return;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn respond_prompt(
        &self,
        request: Request<pb::RespondPromptRequest>,
    ) -> Result<Response<pb::Run>, Status> {
        self.tokens.check(&request, Access::Write)?;
        let b = request.into_inner();
        Ok(Response::new(
            self.blocking(move |d| d.respond(&b.run_id, &b.prompt_id, b.accept, &b.note))
                .await?,
        ))
    }

    async fn pause_run(
        &self,
        request: Request<pb::PauseRunRequest>,
    ) -> Result<Response<pb::Run>, Status> {
        self.tokens.check(&request, Access::Write)?;
        let b = request.into_inner();
        Ok(Response::new(
            self.blocking(move |d| d.pause(&b.run_id, b.immediate))
                .await?,
        ))
    }

    async fn resume_run(
        &self,
        request: Request<pb::ResumeRunRequest>,
    ) -> Result<Response<pb::Run>, Status> {
        self.tokens.check(&request, Access::Write)?;
        let id = request.into_inner().run_id;
        Ok(Response::new(self.blocking(move |d| d.resume(&id)).await?))
    }

    async fn abort_run(
        &self,
        request: Request<pb::AbortRunRequest>,
    ) -> Result<Response<pb::Run>, Status> {
        self.tokens.check(&request, Access::Write)?;
        let b = request.into_inner();
        Ok(Response::new(
            self.blocking(move |d| d.abort(&b.run_id, &b.reason))
                .await?,
        ))
    }

    async fn get_result(
        &self,
        request: Request<pb::GetResultRequest>,
    ) -> Result<Response<pb::RunResult>, Status> {
        self.tokens.check(&request, Access::Read)?;
        let id = request.into_inner().run_id;
        Ok(Response::new(self.blocking(move |d| d.result(&id)).await?))
    }

    async fn resolve(
        &self,
        request: Request<pb::ResolveRequest>,
    ) -> Result<Response<pb::RunResult>, Status> {
        self.tokens.check(&request, Access::Write)?;
        let b = request.into_inner();
        Ok(Response::new(
            self.blocking(move |d| d.resolve(&b.run_id, &b.solver, &b.model))
                .await?,
        ))
    }

    async fn approve(
        &self,
        request: Request<pb::ApproveRequest>,
    ) -> Result<Response<pb::RunResult>, Status> {
        self.tokens.check(&request, Access::Write)?;
        let b = request.into_inner();
        Ok(Response::new(
            self.blocking(move |d| d.approve(&b.run_id, &b.by)).await?,
        ))
    }

    async fn get_certificate(
        &self,
        request: Request<pb::GetCertificateRequest>,
    ) -> Result<Response<pb::CertificateDocuments>, Status> {
        self.tokens.check(&request, Access::Read)?;
        let id = request.into_inner().run_id;
        Ok(Response::new(
            self.blocking(move |d| d.certificate_documents(&id)).await?,
        ))
    }

    type ExportReadingsStream = ServerStream<pb::Chunk>;

    async fn export_readings(
        &self,
        request: Request<pb::ExportReadingsRequest>,
    ) -> Result<Response<Self::ExportReadingsStream>, Status> {
        self.tokens.check(&request, Access::Read)?;
        let id = request.into_inner().run_id;
        let bytes = self.blocking(move |d| d.export(&id)).await?;
        let chunks: Vec<Result<pb::Chunk, Status>> = bytes
            .chunks(CHUNK_BYTES)
            .map(|c| Ok(pb::Chunk { data: c.to_vec() }))
            .collect();
        Ok(Response::new(Box::pin(tokio_stream::iter(chunks))))
    }
}
