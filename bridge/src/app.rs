//! What the `mti-bridge` binary does, as a library: load and check its sections of the
//! configuration file, then run the configured direction (and, with `[view] enabled`, the
//! Foxglove server beside it) until a stop flag is raised.

use crate::BridgeError;
use crate::config::{BridgeConfig, Role};
use crate::view::{self, ViewConfig};
use mti_config::ConfigFile;
use mti_driver::config::DriverConfig;
use mti_schemas::config::{ClientConfig, TransportConfig};
use std::sync::atomic::{AtomicBool, Ordering};

/// The sections the bridge and `mti view` read, each checked.
#[derive(Debug, Clone)]
pub struct Settings {
    /// `[bridge]`.
    pub bridge: BridgeConfig,
    /// `[view]`.
    pub view: ViewConfig,
    /// `[transport]`: the local iceoryx2 instance.
    pub transport: TransportConfig,
    /// `[client]`: how the bridge subscribes.
    pub client: ClientConfig,
    /// `[driver]`: the device noise behind the ROS 2 covariances.
    pub driver: DriverConfig,
    /// Where the values came from (the file, or the defaults), for messages.
    pub origin: String,
}

impl Settings {
    /// Reads the sections of `file` and checks them; the command line's overrides are then
    /// applied by the caller and checked with [`Settings::validate`].
    pub fn load(file: &ConfigFile) -> Result<Self, BridgeError> {
        let s = Self {
            bridge: file.section("bridge")?,
            view: file.section("view")?,
            transport: file.section("transport")?,
            client: file.section("client")?,
            driver: file.section("driver")?,
            origin: file.origin(),
        };
        mti_transport::iceoryx_config(&s.transport)?;
        s.client.validate(&s.origin)?;
        s.validate()?;
        Ok(s)
    }

    /// Checks `[bridge]` and `[view]` (again, after overrides).
    pub fn validate(&self) -> Result<(), BridgeError> {
        self.bridge.validate(&self.origin)?;
        self.view.validate(&self.origin)?;
        Ok(())
    }

    /// The ROS 2 covariances from `[driver]`'s noise.
    pub fn variances(&self) -> crate::ros2::messages::Variances {
        crate::variances(&self.driver, self.bridge.mag_tesla_per_unit)
    }
}

/// What a bridge run carried.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Summary {
    /// An export run's counts.
    Export(crate::export::ExportCounts),
    /// An import run's counts.
    Import(crate::import::ImportCounts),
}

/// Runs the bridge for `device` in `[bridge] role` until `stop` is set; with `[view]
/// enabled` the Foxglove server runs beside it on its own thread, and the failure of either
/// stops both.
pub fn run(s: &Settings, device: &str, stop: &AtomicBool) -> Result<Summary, BridgeError> {
    mti_schemas::names::validate_device(device)?;
    std::thread::scope(|scope| {
        let viewer = s.view.enabled.then(|| {
            scope.spawn(|| {
                let r = view::run(s, device, stop, |_| ());
                if r.is_err() {
                    stop.store(true, Ordering::Relaxed);
                }
                r
            })
        });
        let bridged = bridge(s, device, stop);
        stop.store(true, Ordering::Relaxed);
        if let Some(v) = viewer {
            match v.join() {
                Ok(r) => {
                    r?;
                }
                Err(_) => return Err(BridgeError::ViewPanicked),
            }
        }
        bridged
    })
}

fn bridge(s: &Settings, device: &str, stop: &AtomicBool) -> Result<Summary, BridgeError> {
    let b = &s.bridge;
    let session = crate::session::open(b)?;
    tracing::info!(zid = %session.zid(), role = ?b.role, listen = ?b.listen, connect = ?b.connect, "zenoh session open");
    Ok(match b.role {
        Role::Export => {
            let c = crate::export::run(
                &session,
                b,
                device,
                &s.transport,
                &s.client,
                s.variances(),
                stop,
            )?;
            tracing::info!(
                raw = c.raw,
                filtered = c.filtered,
                device = c.device,
                ros2 = c.ros2,
                "stopped"
            );
            Summary::Export(c)
        }
        Role::Import => {
            let c = crate::import::run(&session, b, device, &s.transport, stop)?;
            tracing::info!(
                raw = c.raw,
                filtered = c.filtered,
                device = c.device,
                refused = c.refused,
                "stopped"
            );
            Summary::Import(c)
        }
    })
}
