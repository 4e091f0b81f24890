//! Opening the zenoh session of a `[bridge]` section.

use crate::config::BridgeConfig;
use thiserror::Error;
use zenoh::Wait;

/// Why the zenoh session could not be opened.
#[derive(Debug, Error)]
pub enum SessionError {
    /// The zenoh configuration file could not be read or parsed.
    #[error("bridge.zenoh_config {path}: {detail}")]
    ConfigFile {
        /// The file.
        path: String,
        /// zenoh's error.
        detail: String,
    },
    /// A value was refused by zenoh's configuration.
    #[error("bridge.{key} = {value}: refused by zenoh: {detail}")]
    Key {
        /// The `[bridge]` key.
        key: &'static str,
        /// The value as JSON.
        value: String,
        /// zenoh's error.
        detail: String,
    },
    /// zenoh could not open the session (an endpoint that cannot be listened on …).
    #[error("cannot open the zenoh session (listen {listen:?}, connect {connect:?}): {detail}")]
    Open {
        /// The listen endpoints.
        listen: Vec<String>,
        /// The connect endpoints.
        connect: Vec<String>,
        /// zenoh's error.
        detail: String,
    },
}

/// How often a connect endpoint that is not (or no longer) reachable is tried again, ms: a
/// bridge whose far side restarts reconnects within this.
const RECONNECT_PERIOD_MS: u32 = 200;

/// The zenoh configuration of `b`: its file (if any), then mode, endpoints and scouting.
pub fn zenoh_config(b: &BridgeConfig) -> Result<zenoh::Config, SessionError> {
    let mut c = match &b.zenoh_config {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| SessionError::ConfigFile {
            path: path.clone(),
            detail: e.to_string(),
        })?,
        None => zenoh::Config::default(),
    };
    let mut set = |key: &'static str, zkey: &str, value: String| {
        c.insert_json5(zkey, &value).map_err(|e| SessionError::Key {
            key,
            value: value.clone(),
            detail: e.to_string(),
        })
    };
    let json = |v: &[String]| serde_json::to_string(v).unwrap_or_default();
    set("mode", "mode", format!("\"{}\"", b.mode.as_str()))?;
    if !b.connect.is_empty() {
        set("connect", "connect/endpoints", json(&b.connect))?;
        // keep trying: the far bridge may start later or restart
        set("connect", "connect/timeout_ms", "-1".to_owned())?;
        set("connect", "connect/exit_on_failure", "false".to_owned())?;
        set(
            "connect",
            "connect/retry",
            format!(
                "{{ period_init_ms: {RECONNECT_PERIOD_MS}, period_max_ms: {RECONNECT_PERIOD_MS}, period_increase_factor: 1.0 }}"
            ),
        )?;
    }
    if !b.listen.is_empty() {
        set("listen", "listen/endpoints", json(&b.listen))?;
    }
    set(
        "multicast_scouting",
        "scouting/multicast/enabled",
        b.multicast_scouting.to_string(),
    )?;
    Ok(c)
}

/// Opens the session.
pub fn open(b: &BridgeConfig) -> Result<zenoh::Session, SessionError> {
    let c = zenoh_config(b)?;
    zenoh::open(c).wait().map_err(|e| SessionError::Open {
        listen: b.listen.clone(),
        connect: b.connect.clone(),
        detail: e.to_string(),
    })
}
