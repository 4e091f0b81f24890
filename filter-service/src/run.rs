//! The filter process in-process ([`serve`]): the [`FilterService`] for one device, its
//! counters on `mti/<device>/filter_stats` ([`FilterStats`]) as it starts and as it stops,
//! and the lines it logs around them. `mti-filter` parses its command line and calls this.

use crate::config::FilterConfig;
use crate::service::{FilterService, ServiceError, ServiceStats};
use iceoryx2::prelude::Node;
use mti_schemas::names::filter_stats_service_name;
use mti_schemas::stats::{FilterStats, Phase};
use mti_schemas::time::monotonic_ns;
use mti_transport::{Delivery, FilterStatsPublisher, Ipc};
use std::sync::atomic::AtomicBool;
use thiserror::Error;

/// Why the filter process could not run.
#[derive(Debug, Error)]
pub enum RunError {
    /// The service could not start or failed while running.
    #[error("the filter service for device {device}: {source}")]
    Service {
        /// The device.
        device: String,
        /// What failed.
        source: ServiceError,
    },
}

/// The counters of `stats`, taken now.
pub fn filter_stats(stats: &ServiceStats, phase: Phase) -> FilterStats {
    FilterStats {
        stamp_ns: monotonic_ns(),
        published: stats.published,
        sessions: stats.bank.sessions,
        missed: stats.bank.missed,
        dead_nodes_cleaned: mti_transport::dead_nodes_cleaned(),
        stopped: phase.stopped_field(),
    }
}

/// Runs the filter service for `device` until `stop` is raised; sends its counters on
/// `mti/<device>/filter_stats` as it starts and as it stops, and returns them.
pub fn serve(
    node: &Node<Ipc>,
    device: &str,
    filter: FilterConfig,
    buffer_size: usize,
    delivery: Delivery,
    stop: &AtomicBool,
) -> Result<ServiceStats, RunError> {
    let failed = |source: ServiceError| RunError::Service {
        device: device.to_owned(),
        source,
    };
    let (algorithm, busy_poll, spin_before_sleep_us) = (
        filter.algorithm,
        filter.busy_poll,
        filter.spin_before_sleep_us,
    );
    // the topics first: a second filter for the device is refused before anything else
    let mut service =
        FilterService::new(node, device, filter, buffer_size, delivery).map_err(failed)?;
    let counters = FilterStatsPublisher::create(node, &filter_stats_service_name(device))
        .map_err(|e| failed(e.into()))?;
    let send = |stats: &FilterStats| {
        if let Err(e) = counters.publish(stats) {
            tracing::warn!(error = %e, "cannot send the filter's counters");
        }
    };
    send(&filter_stats(&service.stats(), Phase::Running));
    tracing::info!(%algorithm, device, busy_poll, spin_before_sleep_us, "filtering");
    let stats = service.run(stop).map_err(failed)?;
    send(&filter_stats(&stats, Phase::Stopped));
    tracing::info!(
        published = stats.published,
        sessions = stats.bank.sessions,
        missed = stats.bank.missed,
        "stopped"
    );
    Ok(stats)
}
