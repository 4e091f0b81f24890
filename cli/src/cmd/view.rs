//! `mti view [--host H] [--port P] [--no-ros2]`: a live Foxglove connection to the device's
//! topics (the Foxglove WebSocket server of `mti_bridge::view`) until Ctrl-C.

use crate::common::{Common, stop_flag};
use anyhow::Result;
use clap::Args;
use mti_bridge::app::Settings;

/// Arguments of `mti view`.
#[derive(Debug, Args)]
pub(crate) struct ViewArgs {
    /// Address to listen on, overriding `[view] host` (0.0.0.0: every interface).
    #[arg(long)]
    host: Option<String>,
    /// TCP port, overriding `[view] port` (0: the system chooses; the log says which).
    #[arg(long)]
    port: Option<u16>,
    /// Serve only the mti JSON channels, not the ROS 2 messages.
    #[arg(long)]
    no_ros2: bool,
}

/// Runs `mti view`.
pub(crate) fn run(common: &Common, args: ViewArgs) -> Result<()> {
    let mut s = Settings::load(&common.file()?)?;
    if let Some(h) = args.host {
        s.view.host = h;
    }
    if let Some(p) = args.port {
        s.view.port = p;
    }
    if args.no_ros2 {
        s.view.ros2 = false;
    }
    s.validate()?;
    mti_schemas::names::validate_device(&common.device)?;
    let stop = stop_flag()?;
    let host = s.view.host.clone();
    let c = mti_bridge::view::run(&s, &common.device, &stop, |port| {
        eprintln!("Foxglove: open a connection to ws://{host}:{port} (Ctrl-C stops)");
    })?;
    eprintln!(
        "served {} raw, {} filtered, {} device and {} ROS 2 messages",
        c.raw, c.filtered, c.device, c.ros2
    );
    Ok(())
}
