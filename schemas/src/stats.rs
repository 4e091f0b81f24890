//! The processes' counters on latest-value services: the driver's ([`DriverStats`]) on
//! `mti/<device>/stats` ([`crate::names::stats_service_name`]) once a second and when it
//! stops, the filter service's ([`FilterStats`]) on `mti/<device>/filter_stats`
//! ([`crate::names::filter_stats_service_name`]) when it starts and when it stops; the latest
//! is kept for late subscribers. Tools and tests read these instead of the processes' logs.

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// When counters are taken: while the process runs, or as it stops (their `stopped` field).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// The process runs: more counts follow.
    Running,
    /// The process stops: these are its final counts.
    Stopped,
}

impl Phase {
    /// The value of the counters' `stopped` field: 1 when stopped, else 0.
    pub fn stopped_field(self) -> u64 {
        u64::from(self == Phase::Stopped)
    }
}

/// The driver's counters since it started (over every session and reconnection).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("mti.DriverStats.v2")]
#[repr(C)]
pub struct DriverStats {
    /// The current session id (as in the samples' `session`).
    pub session: u64,
    /// When these counts were taken, `CLOCK_MONOTONIC` ns.
    pub stamp_ns: u64,
    /// Samples published, over every session.
    pub published: u64,
    /// Sessions started (1 plus each new replay pass).
    pub sessions: u64,
    /// Serial: MTData2 frames turned into samples.
    pub samples: u64,
    /// Serial: frames missing according to PacketCounter (steps above 1).
    pub lost_frames: u64,
    /// Serial: frames with a repeated PacketCounter (skipped).
    pub duplicate_frames: u64,
    /// Serial: MTData2 frames with a valid checksum whose payload did not decode.
    pub bad_mtdata2: u64,
    /// Serial: valid frames the decoder yielded.
    pub frames: u64,
    /// Serial: frame candidates rejected for their checksum.
    pub bad_checksums: u64,
    /// Serial: frame candidates rejected for an impossible header.
    pub bad_headers: u64,
    /// Serial: bytes that were not part of a valid frame.
    pub bytes_skipped: u64,
    /// Serial: bytes the decoder consumed in total.
    pub bytes_consumed: u64,
    /// Serial: successful reconnections after the first connection.
    pub reconnects: u64,
    /// Serial: times the device restarted (its SampleTimeFine went back).
    pub device_restarts: u64,
    /// Dead iceoryx2 nodes (processes killed without cleaning up) the driver removed, or waited
    /// for another process to remove, as it created its node.
    pub dead_nodes_cleaned: u64,
    /// 1 in the sample the driver sends as it stops (the final counts), else 0.
    pub stopped: u64,
}

/// The filter service's counters since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("mti.FilterStats.v2")]
#[repr(C)]
pub struct FilterStats {
    /// When these counts were taken, `CLOCK_MONOTONIC` ns.
    pub stamp_ns: u64,
    /// Filtered samples published.
    pub published: u64,
    /// Raw sessions the filter bank followed.
    pub sessions: u64,
    /// Raw samples the service missed (its `raw` queue overflowed).
    pub missed: u64,
    /// Dead iceoryx2 nodes (processes killed without cleaning up) the service removed, or
    /// waited for another process to remove, as it created its node.
    pub dead_nodes_cleaned: u64,
    /// 1 in the sample the service sends as it stops (the final counts), else 0.
    pub stopped: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_type_name_is_versioned_and_json_round_trips() {
        // SAFETY: type_name only returns the static string set by the derive.
        let name = unsafe { DriverStats::type_name() };
        assert_eq!(name, "mti.DriverStats.v2");
        let s = DriverStats {
            session: 7,
            lost_frames: 3,
            stopped: 1,
            ..DriverStats::default()
        };
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains("\"lost_frames\":3"), "{text}");
        let back: DriverStats = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
    }
}
