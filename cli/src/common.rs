//! The options every `mti` command takes ([`Common`], shared with `mti-dev` through
//! `mti-logging`), and the client of the instance and device they name.

use anyhow::{Context, Result};
use mti_client::Client;
use mti_config::{ClientConfig, TransportConfig};
pub(crate) use mti_logging::{Common, stop_flag};

/// A client of the configured instance and device.
pub(crate) fn client(common: &Common) -> Result<Client> {
    let file = common.file()?;
    let transport: TransportConfig = file.get()?;
    let client: ClientConfig = file.get()?;
    Client::with_config(&common.device, &transport, &client)
        .with_context(|| format!("connecting to device {}", common.device))
}
