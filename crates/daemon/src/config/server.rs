//! `[server]`, `[web]` and `[metrics]`: the gRPC endpoint, its TLS and tokens, the browser
//! console's endpoint, and the Prometheus endpoint.

use super::defaults::{DEFAULT_LISTEN, DEFAULT_METRICS_LISTEN, DEFAULT_WEB_LISTEN};
use super::error::ConfigError;
use super::paths::resolve;
use super::prelude::*;
use super::source::Source;

/// `[metrics]`: `/metrics` in the Prometheus text format (see [`crate::ops::metrics`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricsConfig {
    /// The socket address to serve on. Default [`DEFAULT_METRICS_LISTEN`] (loopback).
    pub listen: SocketAddr,
}

/// `[web]`: the operator's console in the browser (see [`crate::api::web`]): its page and the
/// same `trical.v1` API over gRPC-Web, with `[server]`'s TLS and tokens.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WebConfig {
    /// The socket address to serve on. Default [`DEFAULT_WEB_LISTEN`] (loopback).
    pub listen: SocketAddr,
    /// The console's address as the lab reaches it (`https://bench-2.lab:8080/`), shown on the
    /// other benches' lab page; none: the address it serves on.
    pub public_url: Option<String>,
}

/// `[server]`: where and how the gRPC API listens.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ServerConfig {
    /// The socket address to listen on. Default `127.0.0.1:50051`.
    pub listen: SocketAddr,
    /// TLS certificate and key, when configured.
    pub tls: Option<TlsConfig>,
    /// The accepted bearer tokens; empty: no authentication.
    pub tokens: Vec<ApiToken>,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            listen: DEFAULT_LISTEN.parse().expect("valid default address"),
            tls: None,
            tokens: Vec::new(),
        }
    }
}

impl ServerConfig {
    /// True when every call must carry `authorization: Bearer <token>`.
    pub fn auth_required(&self) -> bool {
        !self.tokens.is_empty()
    }

    /// The role of a presented token, if it is one of the configured tokens (compared in
    /// constant time for tokens of equal length).
    pub fn role_of(&self, presented: &str) -> Option<TokenRole> {
        self.tokens
            .iter()
            .find(|t| t.matches(presented))
            .map(|t| t.role)
    }
}

/// A TLS certificate chain and private key (PEM files), paths resolved.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TlsConfig {
    /// The certificate chain, PEM.
    pub cert_path: PathBuf,
    /// The private key, PEM.
    pub key_path: PathBuf,
}

/// What a token allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TokenRole {
    /// Everything: start, pause, resume, abort runs, answer prompts.
    Operator,
    /// Read and watch only.
    Viewer,
}

impl TokenRole {
    /// `operator` or `viewer`.
    pub fn name(self) -> &'static str {
        match self {
            TokenRole::Operator => "operator",
            TokenRole::Viewer => "viewer",
        }
    }

    /// True when this role may call mutating RPCs.
    pub fn may_mutate(self) -> bool {
        self == TokenRole::Operator
    }
}

impl fmt::Display for TokenRole {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One accepted bearer token. Its secret never appears in `Debug` output nor in the
/// serialised form (which gives the role and, for `token_env`, the variable's name).
#[derive(Clone, PartialEq, Eq, Serialize)]
pub struct ApiToken {
    /// What the token allows.
    pub role: TokenRole,
    /// The environment variable it was read from (`token_env`), or `None` for an inline
    /// `token`.
    pub token_env: Option<String>,
    #[serde(skip)]
    pub(super) secret: Secret,
}

impl ApiToken {
    /// A token with the given role and secret (for tests and programmatic configs).
    pub fn new(role: TokenRole, secret: impl Into<String>) -> Self {
        ApiToken {
            role,
            token_env: None,
            secret: Secret(secret.into()),
        }
    }

    /// The secret itself: compare with [`ApiToken::matches`] rather than `==`.
    pub fn secret(&self) -> &str {
        &self.secret.0
    }

    /// True when `presented` is this token (constant time in the length of the secret).
    pub fn matches(&self, presented: &str) -> bool {
        let a = self.secret.0.as_bytes();
        let b = presented.as_bytes();
        if a.len() != b.len() {
            return false;
        }
        a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
    }
}

impl fmt::Debug for ApiToken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ApiToken")
            .field("role", &self.role)
            .field("token_env", &self.token_env)
            .field("secret", &"<redacted>")
            .finish()
    }
}

/// A secret string: `Debug` prints `<redacted>`; no `Serialize`.
#[derive(Clone, PartialEq, Eq, Deserialize)]
#[serde(transparent)]
pub struct Secret(pub(super) String);

impl Secret {
    /// The secret itself, for the one place that uses it.
    pub fn expose(&self) -> &str {
        &self.0
    }
}

impl fmt::Debug for Secret {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("<redacted>")
    }
}

pub(super) fn build_metrics(
    src: &Source<'_>,
    raw: RawMetrics,
) -> Result<MetricsConfig, ConfigError> {
    let listen = match raw.listen {
        None => DEFAULT_METRICS_LISTEN
            .parse()
            .expect("valid default address"),
        Some(text) => text.trim().parse::<SocketAddr>().map_err(|_| {
            src.invalid(
                "metrics.listen",
                format!(
                    "[metrics] listen = \"{text}\" is not an IP:port socket address \
                     (e.g. {DEFAULT_METRICS_LISTEN})"
                ),
            )
        })?,
    };
    Ok(MetricsConfig { listen })
}

pub(super) fn build_web(src: &Source<'_>, raw: RawWeb) -> Result<WebConfig, ConfigError> {
    let listen = match raw.listen {
        None => DEFAULT_WEB_LISTEN.parse().expect("valid default address"),
        Some(text) => text.trim().parse::<SocketAddr>().map_err(|_| {
            src.invalid(
                "web.listen",
                format!(
                    "[web] listen = \"{text}\" is not an IP:port socket address \
                     (e.g. {DEFAULT_WEB_LISTEN})"
                ),
            )
        })?,
    };
    let public_url = match raw.public_url.map(|u| u.trim().to_string()) {
        Some(url) if !(url.starts_with("http://") || url.starts_with("https://")) => {
            return Err(src.invalid(
                "web.public_url",
                format!("[web] public_url = \"{url}\" is not an http:// or https:// URL"),
            ))
        }
        other => other,
    };
    Ok(WebConfig { listen, public_url })
}

pub(super) fn build_server(
    src: &Source<'_>,
    dir: &Path,
    raw: RawServer,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<ServerConfig, ConfigError> {
    let listen = match raw.listen {
        None => ServerConfig::default().listen,
        Some(text) => text.trim().parse::<SocketAddr>().map_err(|_| {
            src.invalid(
                "server.listen",
                format!(
                    "[server] listen = \"{text}\" is not an IP:port socket address \
                     (e.g. 127.0.0.1:50051 or [::1]:50051)"
                ),
            )
        })?,
    };
    let tls = match (raw.tls_cert, raw.tls_key) {
        (None, None) => None,
        (Some(_), None) => {
            return Err(src.invalid(
                "server.tls_cert",
                "[server] tls_cert is set but tls_key is not: give both or neither".into(),
            ))
        }
        (None, Some(_)) => {
            return Err(src.invalid(
                "server.tls_key",
                "[server] tls_key is set but tls_cert is not: give both or neither".into(),
            ))
        }
        (Some(cert), Some(key)) => {
            let cert_path = resolve(dir, &cert);
            let key_path = resolve(dir, &key);
            for (field, given, path) in [
                ("tls_cert", &cert, &cert_path),
                ("tls_key", &key, &key_path),
            ] {
                if !path.is_file() {
                    return Err(src.invalid(
                        &format!("server.{field}"),
                        format!(
                            "[server] {field} = \"{}\": no such file ({})",
                            given.display(),
                            path.display()
                        ),
                    ));
                }
            }
            Some(TlsConfig {
                cert_path,
                key_path,
            })
        }
    };
    let mut tokens: Vec<ApiToken> = Vec::new();
    for (i, t) in raw.tokens.into_iter().enumerate() {
        let field = format!("server.tokens[{i}]");
        let label = format!("[[server.tokens]] #{}", i + 1);
        let (secret, token_env) = match (t.token, t.token_env) {
            (Some(secret), None) => (secret, None),
            (None, Some(var)) => {
                let value = env(&var).ok_or_else(|| {
                    src.invalid(
                        &format!("{field}.token_env"),
                        format!(
                            "{label}: token_env = \"{var}\": the environment variable {var} \
                             is not set"
                        ),
                    )
                })?;
                (Secret(value), Some(var))
            }
            _ => {
                return Err(src.invalid(
                    &field,
                    format!(
                        "{label} ({}): give exactly one of token or token_env",
                        t.role
                    ),
                ))
            }
        };
        let what = match &token_env {
            Some(var) => format!("the environment variable {var}"),
            None => "token".to_string(),
        };
        if secret.0.trim().is_empty() {
            return Err(src.invalid(&field, format!("{label}: {what} is empty")));
        }
        if secret.0.trim() != secret.0 || secret.0.chars().any(|c| c.is_control()) {
            return Err(src.invalid(
                &field,
                format!("{label}: {what} has surrounding spaces or control characters"),
            ));
        }
        if tokens.iter().any(|other| other.secret == secret) {
            return Err(src.invalid(
                &field,
                format!("{label}: {what} repeats an earlier token (each token must be unique)"),
            ));
        }
        tokens.push(ApiToken {
            role: t.role,
            token_env,
            secret,
        });
    }
    Ok(ServerConfig {
        listen,
        tls,
        tokens,
    })
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMetrics {
    pub(super) listen: Option<String>,
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawWeb {
    pub(super) listen: Option<String>,
    pub(super) public_url: Option<String>,
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawServer {
    pub(super) listen: Option<String>,
    pub(super) tls_cert: Option<PathBuf>,
    pub(super) tls_key: Option<PathBuf>,
    #[serde(default)]
    pub(super) tokens: Vec<RawToken>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawToken {
    pub(super) role: TokenRole,
    pub(super) token: Option<Secret>,
    pub(super) token_env: Option<String>,
}
