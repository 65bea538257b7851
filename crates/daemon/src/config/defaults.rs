//! The configuration's defaults and accepted ranges that more than one section uses.

/// The config file the daemon reads when none is given.
pub const DEFAULT_CONFIG_PATH: &str = "config/sim.toml";

/// The default listen address: loopback only.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:50051";

/// Where `[metrics]` serves `/metrics` when it names no address: loopback, Prometheus's
/// registered default port range.
pub const DEFAULT_METRICS_LISTEN: &str = "127.0.0.1:9464";
/// Where `[web]` serves the browser console when it names no address: loopback.
pub const DEFAULT_WEB_LISTEN: &str = "127.0.0.1:50052";

/// Standard gravity, m/s^2: `[site]` when neither `g_mps2` nor `latitude_deg` is given.
pub const STANDARD_GRAVITY_MPS2: f64 = trical_solver::units::STANDARD_GRAVITY_MPS2;

/// The accepted range of local gravity, m/s^2 (Earth's surface is 9.76..9.84).
pub const G_RANGE_MPS2: std::ops::RangeInclusive<f64> = 9.7..=9.9;
