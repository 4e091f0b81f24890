//! Gap accounting from `seq` and `session`.

/// What one sample's `(session, seq)` means for the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqEvent {
    /// The next sample of the current session, `missed` samples after the previous one
    /// received (0 when contiguous).
    InOrder {
        /// Samples skipped just before this one.
        missed: u64,
    },
    /// The first sample of a new publisher session. `missed` counts this session's samples
    /// before this one when an earlier session had been seen (a restart we followed); on the
    /// very first sample of a subscription it is 0 (we joined mid-stream).
    NewSession {
        /// Samples of the new session missed before this one.
        missed: u64,
    },
    /// A `seq` that did not increase within a session: a duplicate or a sample out of order.
    Backwards,
}

/// Tracks received / missed counts per session.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeqAccounting {
    current: Option<(u64, u64)>,
    /// Samples accepted in order.
    pub received: u64,
    /// Samples known to be missed (gaps in `seq`).
    pub missed: u64,
    /// Sessions seen.
    pub sessions: u64,
    /// Samples whose `seq` went backwards within a session.
    pub backwards: u64,
    /// Samples accounted in order and then rejected by the reader (invalid values): moved
    /// out of `received`.
    pub invalid: u64,
}

impl SeqAccounting {
    /// Accounts one sample.
    pub fn observe(&mut self, session: u64, seq: u64) -> SeqEvent {
        let event = match self.current {
            Some((s, last)) if s == session => {
                if seq > last {
                    SeqEvent::InOrder {
                        missed: seq - last - 1,
                    }
                } else {
                    SeqEvent::Backwards
                }
            }
            Some(_) => SeqEvent::NewSession { missed: seq },
            None => SeqEvent::NewSession { missed: 0 },
        };
        match event {
            SeqEvent::InOrder { missed } | SeqEvent::NewSession { missed } => {
                if matches!(event, SeqEvent::NewSession { .. }) {
                    self.sessions += 1;
                }
                self.missed += missed;
                self.received += 1;
                self.current = Some((session, seq));
            }
            SeqEvent::Backwards => self.backwards += 1,
        }
        event
    }

    /// Moves the sample just accounted in order from `received` to `invalid`: it arrived but
    /// was not delivered. Its `seq` still counts as seen, so it is not reported as missed.
    pub fn reject_received(&mut self) {
        self.received = self.received.saturating_sub(1);
        self.invalid += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_sessions_and_backwards_are_counted() {
        let mut a = SeqAccounting::default();
        assert_eq!(a.observe(9, 40), SeqEvent::NewSession { missed: 0 });
        assert_eq!(a.observe(9, 41), SeqEvent::InOrder { missed: 0 });
        assert_eq!(a.observe(9, 45), SeqEvent::InOrder { missed: 3 });
        assert_eq!(a.observe(9, 44), SeqEvent::Backwards);
        assert_eq!(a.observe(9, 45), SeqEvent::Backwards);
        assert_eq!(a.observe(7, 2), SeqEvent::NewSession { missed: 2 });
        assert_eq!(
            (a.received, a.missed, a.sessions, a.backwards),
            (4, 5, 2, 2)
        );
        a.observe(7, 3);
        a.reject_received();
        assert_eq!(a.observe(7, 4), SeqEvent::InOrder { missed: 0 });
        assert_eq!((a.received, a.missed, a.invalid), (5, 5, 1));
    }
}
