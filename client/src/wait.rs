//! Waiting on several subscriptions at once.

use crate::ClientError;
use crate::subscription::{ImuSample, Subscription};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use mti_transport::{Ipc, ReceiveError};
use std::time::Duration;

/// Something [`wait_any`] can wait on.
pub trait Waitable {
    /// The listener that wakes it.
    fn wake_listener(&self) -> &Listener<Ipc>;
    /// True when data is queued.
    fn ready(&self) -> bool;
}

impl<T: ImuSample> Waitable for Subscription<T> {
    fn wake_listener(&self) -> &Listener<Ipc> {
        self.listener()
    }
    fn ready(&self) -> bool {
        self.has_samples()
    }
}

/// Waits up to `timeout` until at least one of `subs` has a sample queued; returns the indices
/// of those that do (empty on timeout). Sleeps on the subscriptions' events, no polling.
pub fn wait_any(subs: &[&dyn Waitable], timeout: Duration) -> Result<Vec<usize>, ClientError> {
    let ready = |subs: &[&dyn Waitable]| -> Vec<usize> {
        subs.iter()
            .enumerate()
            .filter(|(_, s)| s.ready())
            .map(|(i, _)| i)
            .collect()
    };
    let now = ready(subs);
    if !now.is_empty() || subs.is_empty() {
        return Ok(now);
    }
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ReceiveError::WaitSetCreate)?;
    let mut guards = Vec::with_capacity(subs.len());
    for s in subs {
        guards.push(
            waitset
                .attach_notification(s.wake_listener())
                .map_err(ReceiveError::WaitSetAttach)?,
        );
    }
    waitset
        .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
        .map_err(ReceiveError::WaitSetRun)?;
    for s in subs {
        // consume the wake-ups so the next wait sleeps again
        let _ = s.wake_listener().try_wait(|_| {});
    }
    drop(guards);
    Ok(ready(subs))
}
