//! Subscribe to an mti-shm device's `raw` or `filtered` IMU samples over iceoryx2 shared
//! memory: zero-copy reads, event-driven wake-ups (or busy polling), and accounting of every
//! sample that was missed.
//!
//! The principal types: a [`Client`] of one device opens a [`Subscription`] to `raw` or
//! `filtered` (any [`ImuSample`]), which yields [`Received`] samples and counts what it got and
//! missed in [`SubscriptionStats`] (by [`SeqAccounting`]); [`SubscriptionThread`] receives on a
//! thread of its own, [`wait_any`] waits on several [`Waitable`]s; the device information and
//! the driver's and filter's stats are latest-value subscribers; every failure is a
//! [`ClientError`].
//!
//! ```
//! use mti_client::Client;
//! use mti_schemas::config::TransportConfig;
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // An isolated instance; a real application uses the defaults (or its config file).
//! let transport = TransportConfig {
//!     prefix: format!("mti_doc_{}_", std::process::id()),
//!     root_path: format!("/tmp/mti-doc-{}/", std::process::id()),
//! };
//! let client = Client::new("imu0", &transport)?;
//! let mut filtered = client.subscribe_filtered()?;
//! // No driver runs in this example, so nothing arrives.
//! if let Some(sample) = filtered.recv_timeout(Duration::from_millis(10))? {
//!     println!("seq {} gyr {:?} rad/s", sample.seq, sample.gyr);
//! }
//! assert_eq!(filtered.stats().received, 0);
//! # drop(filtered); drop(client);
//! # let _ = std::fs::remove_dir_all(&transport.root_path);
//! # for f in std::fs::read_dir("/dev/shm")?.flatten() {
//! #     if f.file_name().to_string_lossy().starts_with(&transport.prefix) {
//! #         std::fs::remove_file(f.path())?;
//! #     }
//! # }
//! # Ok(())
//! # }
//! ```

mod accounting;
mod subscription;
mod threaded;
mod wait;

pub use accounting::{SeqAccounting, SeqEvent};
pub use subscription::{ImuSample, PublisherState, Received, Subscription, SubscriptionStats};
pub use threaded::{Delivered, SubscriptionThread};
pub use wait::{Waitable, wait_any};

use iceoryx2::prelude::Node;
use mti_schemas::config::{ClientConfig, TransportConfig};
use mti_schemas::names::validate_device;
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_transport::{
    DeviceInfoSubscriber, FilterStatsSubscriber, Ipc, StatsSubscriber, TransportError, create_node,
    iceoryx_config,
};
use thiserror::Error;

/// Why a client operation failed.
#[derive(Debug, Error)]
pub enum ClientError {
    /// The device name is unusable.
    #[error(transparent)]
    Device(#[from] mti_schemas::names::InvalidDeviceName),
    /// The transport could not be set up.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A configuration value is out of range.
    #[error(transparent)]
    Config(#[from] mti_schemas::config::ConfigError),
    /// The thread of a [`SubscriptionThread`] could not be started.
    #[error("cannot start the subscription thread: {0}")]
    Thread(#[source] std::io::Error),
    /// The thread of a [`SubscriptionThread`] ended without reporting an error (it panicked).
    #[error("the subscription thread ended unexpectedly")]
    ThreadDied,
}

/// Each per-operation transport error is a [`ClientError::Transport`].
macro_rules! transport_from {
    ($($error:ident),*) => {$(
        impl From<mti_transport::$error> for ClientError {
            fn from(e: mti_transport::$error) -> Self {
                ClientError::Transport(e.into())
            }
        }
    )*};
}
transport_from!(
    InstanceError,
    NodeError,
    OpenError,
    PortError,
    SendError,
    ReceiveError
);

/// A connection to one device's topics: an iceoryx2 node in the configured instance.
pub struct Client {
    node: Node<Ipc>,
    device: String,
    config: ClientConfig,
}

impl Client {
    /// A client of `device` with the default `[client]` settings.
    pub fn new(device: &str, transport: &TransportConfig) -> Result<Self, ClientError> {
        Self::with_config(device, transport, &ClientConfig::default())
    }

    /// A client of `device` with the given `[client]` settings.
    pub fn with_config(
        device: &str,
        transport: &TransportConfig,
        config: &ClientConfig,
    ) -> Result<Self, ClientError> {
        validate_device(device)?;
        config.validate("client config")?;
        let iox = iceoryx_config(transport)?;
        let node = create_node(&iox, "mti-client")?;
        Ok(Self {
            node,
            device: device.to_owned(),
            config: config.clone(),
        })
    }

    /// The device this client reads.
    pub fn device(&self) -> &str {
        &self.device
    }

    /// Subscribes to `mti/<device>/raw`.
    pub fn subscribe_raw(&self) -> Result<Subscription<RawImuSample>, ClientError> {
        self.subscribe()
    }

    /// Subscribes to `mti/<device>/filtered`.
    pub fn subscribe_filtered(&self) -> Result<Subscription<FilteredImuSample>, ClientError> {
        self.subscribe()
    }

    /// Subscribes to `mti/<device>/device`, the driver's device information (id, product
    /// code, firmware, port, rate …), repeated by the driver once a second.
    pub fn subscribe_device_info(&self) -> Result<DeviceInfoSubscriber, ClientError> {
        Ok(DeviceInfoSubscriber::create(&self.node, &self.device)?)
    }

    /// Subscribes to `mti/<device>/stats`, the driver's counters (published, lost frames,
    /// decoder counts, reconnects, session), sent by the driver once a second and as it stops.
    pub fn subscribe_stats(&self) -> Result<StatsSubscriber, ClientError> {
        Ok(StatsSubscriber::create(
            &self.node,
            &mti_schemas::names::stats_service_name(&self.device),
        )?)
    }

    /// Subscribes to `mti/<device>/filter_stats`, the filter service's counters (published,
    /// sessions, missed), sent by the service as it starts and as it stops.
    pub fn subscribe_filter_stats(&self) -> Result<FilterStatsSubscriber, ClientError> {
        Ok(FilterStatsSubscriber::create(
            &self.node,
            &mti_schemas::names::filter_stats_service_name(&self.device),
        )?)
    }

    /// Subscribes to the topic of sample type `T`. Works before the publisher exists: the
    /// subscription connects when it appears, and continues across publisher restarts.
    pub fn subscribe<T: ImuSample>(&self) -> Result<Subscription<T>, ClientError> {
        Subscription::new(&self.node, &self.device, &self.config)
    }
}
