//! # trical-testkit
//!
//! Test support shared by the crates' tests (never linked into a product binary).
//!
//! [`PgCluster`]: a throwaway PostgreSQL server for the tests that need a real one: `initdb`
//! into a temporary directory, `postgres` on a free loopback port (and a socket in the same
//! directory), trust authentication for the user `trical`, stopped and removed on drop. The
//! server binaries come from Debian's `postgresql` package (`/usr/lib/postgresql/*/bin`, which
//! `scripts/install-test-deps.sh` installs) or the `PATH`. PostgreSQL refuses to run as root:
//! under root the cluster belongs to, and runs as, the `postgres` user (`runuser`).

//!
//! [`dcc`]: a written Digital Calibration Certificate validated against the PTB's schema and
//! read back, by `xmllint`.
//!
//! [`tmpfs`]: a tmpfs of its own for a test's data directory, to fill or make read-only.
//!
//! [`browser`]: the console's Playwright scripts run in Debian's Chromium, their result parsed.

#![warn(missing_docs)]

pub mod browser;
pub mod dcc;
pub mod tmpfs;

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// A running throwaway PostgreSQL cluster.
pub struct PgCluster {
    bin: PathBuf,
    dir: tempfile::TempDir,
    port: u16,
    /// Run the server's commands as this user (when the tests run as root).
    run_as: Option<String>,
    running: bool,
    /// The server's certificate (self-signed for `localhost`), when it serves TLS.
    tls_cert: Option<PathBuf>,
}

/// Where `initdb`, `pg_ctl` and `postgres` are: the newest `/usr/lib/postgresql/N/bin`, else
/// the directory of `initdb` on the `PATH`.
fn bin_dir() -> PathBuf {
    let mut versions: Vec<PathBuf> = std::fs::read_dir("/usr/lib/postgresql")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.path().join("bin"))
                .collect()
        })
        .unwrap_or_default();
    versions.retain(|p| p.join("initdb").exists());
    versions.sort();
    if let Some(dir) = versions.pop() {
        return dir;
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .find(|dir| dir.join("initdb").exists())
        .unwrap_or_else(|| {
            panic!(
                "PostgreSQL's server (initdb, pg_ctl) is not installed: run \
                 scripts/install-test-deps.sh (Debian's postgresql package)"
            )
        })
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

impl PgCluster {
    /// Creates and starts a cluster; panics (with the server's output) if it cannot.
    pub fn start() -> PgCluster {
        PgCluster::create(false)
    }

    /// As [`PgCluster::start`], serving TLS too, with a self-signed certificate for
    /// `localhost` ([`PgCluster::ca_cert`]).
    pub fn start_tls() -> PgCluster {
        PgCluster::create(true)
    }

    fn create(tls: bool) -> PgCluster {
        let bin = bin_dir();
        let dir = tempfile::Builder::new()
            .prefix("trical-pg-")
            .tempdir()
            .expect("a temporary directory");
        let run_as = is_root().then(|| "postgres".to_string());
        let data = dir.path().join("data");
        std::fs::create_dir(&data).unwrap();
        let tls_cert = tls.then(|| {
            let certified =
                rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
            let cert = dir.path().join("server.crt");
            std::fs::write(&cert, certified.cert.pem()).unwrap();
            let key = dir.path().join("server.key");
            std::fs::write(&key, certified.key_pair.serialize_pem()).unwrap();
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
            cert
        });
        if let Some(user) = &run_as {
            let status = Command::new("chown")
                .args(["-R", &format!("{user}:{user}")])
                .arg(dir.path())
                .status()
                .expect("chown");
            assert!(status.success(), "chown of the cluster directory to {user}");
        }
        let mut cluster = PgCluster {
            bin,
            dir,
            port: free_port(),
            run_as,
            running: false,
            tls_cert,
        };
        let out = cluster.run(
            "initdb",
            &[
                "-D",
                &data.display().to_string(),
                "-U",
                "trical",
                "-A",
                "trust",
                "-E",
                "UTF8",
                "--no-sync",
            ],
        );
        assert!(out.status.success(), "initdb failed: {}", text(&out));
        cluster.resume();
        cluster
    }

    fn run(&self, program: &str, args: &[&str]) -> Output {
        let program = self.bin.join(program);
        let mut command = match &self.run_as {
            Some(user) => {
                let mut c = Command::new("runuser");
                c.args(["-u", user, "--"]).arg(&program);
                c
            }
            None => Command::new(&program),
        };
        command
            .args(args)
            .current_dir(self.dir.path())
            .output()
            .unwrap_or_else(|e| panic!("{}: {e}", program.display()))
    }

    fn data(&self) -> String {
        self.dir.path().join("data").display().to_string()
    }

    /// The URL of the cluster's `postgres` database for the user `trical`.
    pub fn url(&self) -> String {
        format!("postgres://trical@127.0.0.1:{}/postgres", self.port)
    }

    /// The URL for a TLS connection (`sslmode=require`, host `localhost` as the certificate
    /// names it).
    pub fn tls_url(&self) -> String {
        format!(
            "postgres://trical@localhost:{}/postgres?sslmode=require",
            self.port
        )
    }

    /// The server's certificate (PEM), the one CA a TLS client must trust.
    pub fn ca_cert(&self) -> &Path {
        self.tls_cert
            .as_deref()
            .expect("a cluster started with start_tls")
    }

    /// Runs `sql` with `psql` in the `postgres` database as `trical` (tab-separated rows,
    /// no headers); panics with psql's message when it fails.
    pub fn psql(&self, sql: &str) -> String {
        let out = Command::new(self.bin.join("psql"))
            .args(["-X", "-q", "-A", "-t", "-F", "\t", "-v", "ON_ERROR_STOP=1"])
            .args([
                "-h",
                "127.0.0.1",
                "-p",
                &self.port.to_string(),
                "-U",
                "trical",
            ])
            .args(["-d", "postgres", "-c", sql])
            .output()
            .unwrap_or_else(|e| panic!("{}: {e}", self.bin.join("psql").display()));
        assert!(out.status.success(), "psql {sql:?}: {}", text(&out));
        String::from_utf8_lossy(&out.stdout).to_string()
    }

    /// The directory of the cluster (its data and log).
    pub fn dir(&self) -> &Path {
        self.dir.path()
    }

    /// Stops the server (fast shutdown: clients are disconnected), keeping its data.
    pub fn stop(&mut self) {
        let out = self.run("pg_ctl", &["-D", &self.data(), "-m", "fast", "-w", "stop"]);
        assert!(out.status.success(), "pg_ctl stop failed: {}", text(&out));
        self.running = false;
    }

    /// Starts the server (again) on the same port and data, and waits until it accepts
    /// connections.
    pub fn resume(&mut self) {
        let socket_dir = self.dir.path().display().to_string();
        let log = self.dir.path().join("server.log").display().to_string();
        let mut options = format!(
            "-p {} -k {socket_dir} -c listen_addresses=127.0.0.1 -c fsync=off \
             -c synchronous_commit=off -c full_page_writes=off",
            self.port
        );
        if let Some(cert) = &self.tls_cert {
            let key = cert.with_extension("key");
            options.push_str(&format!(
                " -c ssl=on -c ssl_cert_file={} -c ssl_key_file={}",
                cert.display(),
                key.display()
            ));
        }
        let out = self.run(
            "pg_ctl",
            &[
                "-D",
                &self.data(),
                "-l",
                &log,
                "-o",
                &options,
                "-w",
                "-t",
                "60",
                "start",
            ],
        );
        assert!(
            out.status.success(),
            "pg_ctl start failed: {}\n{}",
            text(&out),
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        let deadline = Instant::now() + Duration::from_secs(30);
        while std::net::TcpStream::connect(("127.0.0.1", self.port)).is_err() {
            assert!(
                Instant::now() < deadline,
                "PostgreSQL does not listen on {}",
                self.port
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        self.running = true;
    }
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

impl Drop for PgCluster {
    fn drop(&mut self) {
        if self.running {
            let _ = self.run(
                "pg_ctl",
                &["-D", &self.data(), "-m", "immediate", "-w", "stop"],
            );
        }
    }
}

/// Asserts that an operation bounded by a configured timeout gave up after about that long: at
/// least 95 % of `configured`, and at most three times it plus 250 ms (room for a loaded 2-core
/// machine, no more). A driver that ignores its timeout, or waits it out ten times over by
/// retrying, fails here; so does one that reports a timeout it never waited for.
pub fn assert_gave_up_after(elapsed: Duration, configured: Duration, what: &str) {
    let at_least = configured.mul_f64(0.95);
    let at_most = configured * 3 + Duration::from_millis(250);
    assert!(
        elapsed >= at_least && elapsed <= at_most,
        "{what}: gave up after {elapsed:?}, but its timeout is {configured:?} (expected \
         {at_least:?} ..= {at_most:?})"
    );
}
