//! Bearer-token authentication: with tokens configured every call needs
//! `authorization: Bearer <token>`; viewer tokens may only read and watch. Tokens are compared
//! in constant time and never logged.

use tonic::{Request, Status};

/// What a call does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Reads or watches.
    Read,
    /// Changes a run.
    Write,
}

/// A token's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// May do everything.
    Operator,
    /// May read and watch.
    Viewer,
}

impl Role {
    /// The role's name in the API (`BenchInfo.caller_role`).
    pub fn name(self) -> &'static str {
        match self {
            Role::Operator => "operator",
            Role::Viewer => "viewer",
        }
    }
}

/// The configured tokens; none means no authentication (loopback use).
#[derive(Clone, Default)]
pub struct Tokens {
    entries: Vec<(String, Role)>,
}

impl std::fmt::Debug for Tokens {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Tokens({} configured)", self.entries.len())
    }
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

impl Tokens {
    /// Tokens with their roles.
    pub fn new(entries: Vec<(String, Role)>) -> Self {
        Tokens { entries }
    }

    /// Whether any token is configured.
    pub fn enabled(&self) -> bool {
        !self.entries.is_empty()
    }

    /// Checks a request's token for the access it needs; the token's role when it passes
    /// (operator for everyone when no tokens are configured).
    pub fn check<T>(&self, request: &Request<T>, access: Access) -> Result<Role, Status> {
        if self.entries.is_empty() {
            return Ok(Role::Operator);
        }
        let header = request.metadata().get("authorization").ok_or_else(|| {
            Status::unauthenticated(
                "this daemon needs a token: send `authorization: Bearer <token>`",
            )
        })?;
        let text = header
            .to_str()
            .map_err(|_| Status::unauthenticated("the authorization header is not text"))?;
        let token = text.strip_prefix("Bearer ").ok_or_else(|| {
            Status::unauthenticated("the authorization header must be `Bearer <token>`")
        })?;
        let role = self
            .entries
            .iter()
            .find(|(t, _)| constant_time_eq(t.as_bytes(), token.as_bytes()))
            .map(|(_, r)| *r)
            .ok_or_else(|| Status::unauthenticated("the token is not valid for this daemon"))?;
        if access == Access::Write && role == Role::Viewer {
            return Err(Status::permission_denied(
                "a viewer token may only read and watch",
            ));
        }
        Ok(role)
    }
}

/// The API tokens from the configuration.
pub fn tokens(config: &crate::config::Config) -> Tokens {
    Tokens::new(
        config
            .server
            .tokens
            .iter()
            .map(|t| {
                let role = match t.role {
                    crate::config::TokenRole::Operator => Role::Operator,
                    crate::config::TokenRole::Viewer => Role::Viewer,
                };
                (t.secret().to_string(), role)
            })
            .collect(),
    )
}
