//! `mti-bridge`: carries one device's topics between iceoryx2 instances on different hosts
//! over zenoh, and publishes them to ROS 2 as rmw_zenoh does.
//!
//! An **export** bridge (on the driver's host) subscribes to `raw`, `filtered` and the device
//! information with `mti-client` and puts them on zenoh under
//! `<key_prefix>/<device>/{raw,filtered,device}` ([`wire`]), and, with `[bridge] ros2`, as
//! `sensor_msgs/msg/Imu` (raw and filtered), `MagneticField` and `Temperature` on rmw_zenoh's
//! key expressions with its attachments and liveliness tokens ([`ros2`]). An **import**
//! bridge (on a far host) subscribes to those keys and publishes the samples unchanged into
//! its own iceoryx2 instance ([`import`]). [`view`] serves the same topics to Foxglove over
//! its WebSocket protocol (`mti view`, or an export bridge with `[view] enabled`).
//!
//! The principal types: [`config::BridgeConfig`] (the `[bridge]` section, with its
//! [`config::Role`]) and [`app::Settings`], from which [`app::run`] runs either role to an
//! [`app::Summary`] ([`export::ExportCounts`] or [`import::ImportCounts`]);
//! [`session::open`] opens the zenoh session; [`wire::WireType`] is what crosses zenoh;
//! [`view::ViewConfig`] configures the Foxglove server; errors are [`BridgeError`].

pub mod app;
pub mod bench;
pub mod config;
pub mod export;
pub mod import;
pub mod ros2;
pub mod session;
pub mod view;
pub mod wire;

use mti_recording::ImuCovariance;
use thiserror::Error;

/// Why the bridge stopped.
#[derive(Debug, Error)]
pub enum BridgeError {
    /// The local iceoryx2 side failed.
    #[error(transparent)]
    Transport(#[from] mti_transport::TransportError),
    /// A subscription failed.
    #[error(transparent)]
    Client(#[from] mti_client::ClientError),
    /// zenoh refused an operation.
    #[error("zenoh: {what} `{key}`: {detail}")]
    Zenoh {
        /// What was attempted.
        what: &'static str,
        /// The key expression.
        key: String,
        /// zenoh's error.
        detail: String,
    },
    /// The zenoh session could not be opened.
    #[error(transparent)]
    Session(#[from] session::SessionError),
    /// The Foxglove WebSocket server could not start.
    #[error("Foxglove WebSocket server on {host}:{port}: {source}")]
    Foxglove {
        /// The address it was to listen on.
        host: String,
        /// The port.
        port: u16,
        /// The SDK's error.
        source: foxglove::FoxgloveError,
    },
    /// A Foxglove channel could not be declared.
    #[error("Foxglove channel `{topic}`: {source}")]
    FoxgloveChannel {
        /// The topic.
        topic: String,
        /// The SDK's error.
        source: foxglove::FoxgloveError,
    },
    /// A configuration value is wrong (the message names the file and key).
    #[error(transparent)]
    Config(#[from] mti_schemas::config::ConfigError),
    /// The device name is not one.
    #[error(transparent)]
    Device(#[from] mti_schemas::names::InvalidDeviceName),
    /// The Foxglove server's thread panicked.
    #[error("the Foxglove server's thread panicked")]
    ViewPanicked,
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

// Each transport operation's own error, kept as the transport's error.
macro_rules! transport_error {
    ($($e:ident),*) => {$(
        impl From<mti_transport::$e> for BridgeError {
            fn from(e: mti_transport::$e) -> Self {
                BridgeError::Transport(e.into())
            }
        }
    )*};
}
transport_error!(
    InstanceError,
    NodeError,
    OpenError,
    PortError,
    SendError,
    ReceiveError
);

/// The covariance diagonals of the ROS 2 messages from the device's noise figures (the
/// `[driver.noise]` densities at the `[driver] rate`, as recordings take them).
pub fn variances(
    driver: &mti_driver::config::DriverConfig,
    tesla_per_unit: f64,
) -> ros2::messages::Variances {
    let n = &driver.noise;
    let mag = n.mag_noise_density * tesla_per_unit;
    ros2::messages::Variances {
        imu: ImuCovariance::from_density(n.gyr.noise_density, n.acc.noise_density, driver.rate),
        mag_t2: mag * mag * driver.rate,
        temperature_c2: n.temperature_noise * n.temperature_noise,
    }
}
