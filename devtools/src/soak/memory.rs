//! Resident memory of a process from `/proc/<pid>/status`, split as the kernel reports it:
//! anonymous pages (the heap: what a leak grows), file pages and shared memory (the
//! iceoryx2 segments, resident once touched).

use serde::Serialize;

/// One reading, MiB.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub(super) struct Mem {
    /// `VmRSS`, MiB.
    pub rss: f64,
    /// `RssAnon`, MiB.
    pub anon: f64,
    /// `RssFile`, MiB.
    pub file: f64,
    /// `RssShmem`, MiB.
    pub shmem: f64,
}

impl Mem {
    /// The reading of `pid`; `None` if it is gone or its status is unreadable.
    pub(super) fn of(pid: u32) -> Option<Self> {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        Self::parse(&status)
    }

    /// Parses a `/proc/<pid>/status` text; `None` without `VmRSS`.
    pub(super) fn parse(status: &str) -> Option<Self> {
        let kib = |key: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.split_whitespace().next())
                .and_then(|v| v.parse::<f64>().ok())
                .map(|v| v / 1024.0)
        };
        Some(Self {
            rss: kib("VmRSS:")?,
            anon: kib("RssAnon:").unwrap_or(0.0),
            file: kib("RssFile:").unwrap_or(0.0),
            shmem: kib("RssShmem:").unwrap_or(0.0),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::Mem;

    #[test]
    fn status_fields_are_read_in_mib() {
        let s = "Name:\tx\nVmRSS:\t    9216 kB\nRssAnon:\t    2048 kB\nRssFile:\t    5120 kB\nRssShmem:\t    2048 kB\n";
        assert_eq!(
            Mem::parse(s),
            Some(Mem {
                rss: 9.0,
                anon: 2.0,
                file: 5.0,
                shmem: 2.0
            })
        );
        assert_eq!(Mem::parse("Name:\tx\n"), None);
        assert!(Mem::of(std::process::id()).is_some_and(|m| m.rss > 0.0));
    }
}
