//! A subscription on a thread of its own, handed over a channel: the way to consume from a
//! thread other than the one that would create the subscription, or from many.

use crate::subscription::{ImuSample, SubscriptionStats};
use crate::{Client, ClientError};
use mti_schemas::config::{ClientConfig, TransportConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

/// A sample copied out of shared memory by a [`SubscriptionThread`], with its accounting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delivered<T> {
    /// The sample.
    pub sample: T,
    /// Samples missed just before this one (see [`crate::Received::missed_before`]).
    pub missed_before: u64,
    /// This sample starts a new driver session.
    pub new_session: bool,
    /// Samples withheld as invalid just before this one.
    pub invalid_before: u64,
}

/// How often the subscription thread looks at its stop flag while no sample arrives.
const STOP_POLL: Duration = Duration::from_millis(50);

/// A subscription owned by a dedicated thread that copies every sample into a bounded
/// channel. The handle is `Send`: move it to any thread. When the consumer falls behind,
/// the channel fills, the thread waits, the iceoryx2 queue fills, and the samples the driver
/// could not deliver show up as `missed_before`, exactly as with a [`crate::Subscription`].
/// Dropping the handle stops the thread.
pub struct SubscriptionThread<T: ImuSample + Send> {
    /// `None` only while dropping (dropped first so that the thread's send fails).
    samples: Option<Receiver<Delivered<T>>>,
    stats: Arc<Mutex<SubscriptionStats>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<(), ClientError>>>,
    service: String,
}

impl<T: ImuSample + Send> SubscriptionThread<T> {
    /// Starts a thread that subscribes to `device`'s topic of `T` and forwards its samples
    /// through a channel of `capacity` samples (at least 1). Returns once the subscription
    /// exists, or with the error that prevented it.
    pub fn spawn(
        device: &str,
        transport: &TransportConfig,
        config: &ClientConfig,
        capacity: usize,
    ) -> Result<Self, ClientError> {
        let (tx, samples) = std::sync::mpsc::sync_channel(capacity.max(1));
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
        let stats = Arc::new(Mutex::new(SubscriptionStats::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (device, transport, config) = (device.to_owned(), transport.clone(), config.clone());
        let (thread_stats, thread_stop) = (Arc::clone(&stats), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name(format!("mti-sub-{}", T::TOPIC.as_str()))
            .spawn(move || {
                run::<T>(
                    &device,
                    &transport,
                    &config,
                    tx,
                    ready_tx,
                    &thread_stats,
                    &thread_stop,
                )
            })
            .map_err(ClientError::Thread)?;
        match ready_rx.recv() {
            Ok(Ok(service)) => Ok(Self {
                samples: Some(samples),
                stats,
                stop,
                thread: Some(thread),
                service,
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            // the thread ended without a word: it panicked
            Err(_) => Err(match thread.join() {
                Ok(Err(e)) => e,
                _ => ClientError::ThreadDied,
            }),
        }
    }

    /// The iceoryx2 service name, `mti/<device>/<topic>`.
    pub fn service_name(&self) -> &str {
        &self.service
    }

    /// Waits for the next sample (forever, or until the thread fails).
    pub fn recv(&mut self) -> Result<Delivered<T>, ClientError> {
        match self.channel()?.recv() {
            Ok(s) => Ok(s),
            Err(_) => Err(self.thread_error()),
        }
    }

    /// Waits up to `timeout` for the next sample.
    pub fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Delivered<T>>, ClientError> {
        match self.channel()?.recv_timeout(timeout) {
            Ok(s) => Ok(Some(s)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(self.thread_error()),
        }
    }

    /// The next sample if one is queued, without waiting.
    pub fn try_recv(&mut self) -> Result<Option<Delivered<T>>, ClientError> {
        match self.channel()?.try_recv() {
            Ok(s) => Ok(Some(s)),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(self.thread_error()),
        }
    }

    /// The subscription's counts, as of the last sample the thread took from shared memory
    /// (samples still in the channel are counted as received).
    pub fn stats(&self) -> SubscriptionStats {
        *self.stats.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn channel(&self) -> Result<&Receiver<Delivered<T>>, ClientError> {
        self.samples.as_ref().ok_or(ClientError::ThreadDied)
    }

    fn thread_error(&mut self) -> ClientError {
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => e,
            _ => ClientError::ThreadDied,
        }
    }
}

impl<T: ImuSample + Send> Drop for SubscriptionThread<T> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        drop(self.samples.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run<T: ImuSample + Send>(
    device: &str,
    transport: &TransportConfig,
    config: &ClientConfig,
    tx: SyncSender<Delivered<T>>,
    ready: SyncSender<Result<String, ClientError>>,
    stats: &Mutex<SubscriptionStats>,
    stop: &AtomicBool,
) -> Result<(), ClientError> {
    let made = Client::with_config(device, transport, config).and_then(|client| {
        let sub = client.subscribe::<T>()?;
        Ok((client, sub))
    });
    let (_client, mut sub) = match made {
        Ok(v) => v,
        Err(e) => {
            let _ = ready.send(Err(e));
            return Ok(());
        }
    };
    let _ = ready.send(Ok(sub.service_name().to_owned()));
    while !stop.load(Ordering::Relaxed) {
        let Some(r) = sub.recv_timeout(STOP_POLL)? else {
            continue;
        };
        let delivered = Delivered {
            sample: *r,
            missed_before: r.missed_before,
            new_session: r.new_session,
            invalid_before: r.invalid_before,
        };
        drop(r);
        *stats.lock().unwrap_or_else(PoisonError::into_inner) = sub.stats();
        // waits for room; fails once the handle is dropped
        if tx.send(delivered).is_err() {
            return Ok(());
        }
    }
    Ok(())
}
