//! One thread per instrument: the actor owns the driver (and so the serial port) and runs the
//! requests sent to it one at a time. If the instrument could not be opened, or was lost, the
//! actor holds no driver and every request first tries to open it again; `reconnect` asks the
//! driver itself to close, wait, reopen and re-send its set-up.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use trical_instruments::{Error, Instrument};

/// Opens a driver (the first time, or after it was lost).
pub type Opener<D> = Box<dyn Fn() -> Result<D, Error> + Send>;

type Job<D> = Box<dyn FnOnce(&mut Slot<D>) + Send>;

/// The driver the actor holds, if any, and how to get one.
pub struct Slot<D> {
    driver: Option<D>,
    open: Opener<D>,
}

impl<D: Instrument + ?Sized> Slot<Box<D>> {
    /// The driver, opening it first if needed.
    pub fn driver(&mut self) -> Result<&mut Box<D>, Error> {
        if self.driver.is_none() {
            self.driver = Some((self.open)()?);
        }
        Ok(self.driver.as_mut().expect("just opened"))
    }

    /// Runs `f` on the driver; a lost link drops the driver so the next request reopens it.
    pub fn with<R>(&mut self, f: impl FnOnce(&mut D) -> Result<R, Error>) -> Result<R, Error> {
        let result = f(self.driver()?.as_mut());
        if let Err(e) = &result {
            if e.is_link_lost() {
                self.driver = None;
            }
        }
        result
    }

    /// Reconnects: the driver's own reconnect when there is one, else a fresh open.
    pub fn reconnect(&mut self) -> Result<(), Error> {
        match self.driver.as_mut() {
            Some(driver) => match driver.reconnect() {
                Ok(()) => Ok(()),
                Err(e) => {
                    self.driver = None;
                    Err(e)
                }
            },
            None => self.driver().map(|_| ()),
        }
    }
}

/// What the rest of the daemon knows about an instrument without asking it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Status {
    /// Its identity string, once it has answered.
    pub identity: Option<String>,
    /// Whether the last request succeeded.
    pub connected: bool,
    /// The last error's text.
    pub last_error: Option<String>,
    /// When it last answered a request (for the metrics' last-reply age).
    pub last_reply: Option<std::time::Instant>,
}

/// A handle to an instrument's thread.
pub struct Actor<D> {
    name: String,
    kind: String,
    port: String,
    /// `role (kind on port)`: how every error of this instrument starts.
    label: String,
    jobs: Option<mpsc::Sender<Job<D>>>,
    status: Arc<Mutex<Status>>,
    thread: Option<JoinHandle<()>>,
}

/// The actor's thread is gone (it never is while the handle lives, short of a panic).
fn gone(port: &str) -> Error {
    Error::Disconnected {
        port: port.to_string(),
        command: "a request".to_string(),
        reason: "the instrument's thread has stopped".to_string(),
    }
}

impl<D: Instrument + ?Sized + 'static> Actor<Box<D>> {
    /// Starts the thread for the instrument of role `name` and driver `kind` (e.g.
    /// `dmm-34401a`) on `port`; the driver is opened on the first request.
    pub fn spawn(name: &str, kind: &str, port: &str, open: Opener<Box<D>>) -> Self {
        let (jobs, inbox) = mpsc::channel::<Job<Box<D>>>();
        // Every log line of the driver (set-up, retries, wire traces) carries the instrument.
        let span = tracing::info_span!("instrument", role = name, kind = kind, port = port);
        let thread = std::thread::Builder::new()
            .name(format!("instrument-{name}"))
            .spawn(move || {
                let _entered = span.enter();
                let mut slot = Slot { driver: None, open };
                for job in inbox {
                    job(&mut slot);
                }
            })
            .expect("spawning an instrument thread");
        Actor {
            name: name.to_string(),
            kind: kind.to_string(),
            port: port.to_string(),
            label: instrument_label(name, kind, port),
            jobs: Some(jobs),
            status: Arc::new(Mutex::new(Status::default())),
            thread: Some(thread),
        }
    }

    /// The instrument's role name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its driver kind (`dmm-34401a`, `scanner-34970a`, `readout-nd28x`, ...).
    pub fn kind(&self) -> &str {
        &self.kind
    }

    /// Its port path.
    pub fn port(&self) -> &str {
        &self.port
    }

    /// `role (kind on port)`, as its errors name it.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// A copy of its status.
    pub fn status(&self) -> Status {
        crate::common::lock(&self.status).clone()
    }

    /// Sends `f` to the thread and returns where its answer will arrive; the status is updated
    /// from the answer.
    pub fn submit<R: Send + 'static>(
        &self,
        f: impl FnOnce(&mut D) -> Result<R, Error> + Send + 'static,
    ) -> mpsc::Receiver<Result<R, Error>> {
        let (reply, answer) = mpsc::sync_channel(1);
        let status = Arc::clone(&self.status);
        let label = self.label.clone();
        let job: Job<Box<D>> = Box::new(move |slot| {
            let result = slot.with(f).map_err(|e| e.named(&label));
            record(&status, slot, &result);
            let _ = reply.send(result);
        });
        if let Some(jobs) = &self.jobs {
            let _ = jobs.send(job);
        }
        answer
    }

    /// Runs `f` on the instrument and waits for the answer.
    pub fn call<R: Send + 'static>(
        &self,
        f: impl FnOnce(&mut D) -> Result<R, Error> + Send + 'static,
    ) -> Result<R, Error> {
        wait(&self.label, self.submit(f))
    }

    /// Reconnects the instrument (driver reconnect or fresh open) and waits.
    pub fn reconnect(&self) -> Result<(), Error> {
        let (reply, answer) = mpsc::sync_channel(1);
        let status = Arc::clone(&self.status);
        let label = self.label.clone();
        let job: Job<Box<D>> = Box::new(move |slot| {
            let result = slot.reconnect().map_err(|e| e.named(&label));
            record(&status, slot, &result);
            let _ = reply.send(result);
        });
        if let Some(jobs) = &self.jobs {
            let _ = jobs.send(job);
        }
        wait(&self.label, answer)
    }
}

/// How an instrument is named in every fault, log line and event: its role and driver kind
/// first, then its port (`dmm_y (dmm-34401a on /dev/ttyUSB1)`).
pub fn instrument_label(role: &str, kind: &str, port: &str) -> String {
    format!("{role} ({kind} on {port})")
}

/// Waits for an answer; the drivers' own timeouts bound every request, so this only guards
/// against a thread that died. `label` names the instrument in that error.
pub fn wait<R>(label: &str, answer: mpsc::Receiver<Result<R, Error>>) -> Result<R, Error> {
    answer
        .recv_timeout(Duration::from_secs(600))
        .unwrap_or_else(|_| Err(gone(label)))
}

fn record<D: Instrument + ?Sized, R>(
    status: &Mutex<Status>,
    slot: &Slot<Box<D>>,
    result: &Result<R, Error>,
) {
    let mut status = crate::common::lock(status);
    status.connected = result.is_ok();
    if result.is_ok() {
        status.last_reply = Some(std::time::Instant::now());
    }
    status.last_error = result.as_ref().err().map(|e| e.to_string());
    if let Some(driver) = &slot.driver {
        status.identity = driver.identity().map(str::to_string);
    }
}

impl<D> Drop for Actor<D> {
    fn drop(&mut self) {
        // Closing the channel ends the thread's loop after its current request.
        self.jobs.take();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}
