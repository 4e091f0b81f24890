//! `mti_shm`, the Python module over `mti-client`: a `Client` of one device, subscriptions
//! to its `raw`, `filtered` and `device` topics, samples as small frozen objects, `drain()` as
//! a numpy structured array laid out exactly like shared memory, and the loss accounting.
//!
//! Like the Rust ports underneath, a client and its subscriptions stay on the Python thread
//! that created them (`unsendable`: another thread gets an exception).

use mti_client::{Client as RustClient, ClientError, ImuSample, Received, Subscription};
use mti_schemas::config::{ClientConfig, TransportConfig};
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_transport::DeviceInfoSubscriber;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use std::time::{Duration, Instant};

pyo3::create_exception!(
    mti_shm,
    MtiError,
    PyRuntimeError,
    "An mti-shm operation failed (transport, device name, configuration)."
);

fn err(e: ClientError) -> PyErr {
    match e {
        ClientError::Device(_) | ClientError::Config(_) => PyValueError::new_err(e.to_string()),
        other => MtiError::new_err(other.to_string()),
    }
}

/// How long one wait lasts before Python's signal handlers run (Ctrl-C stays responsive).
const SIGNAL_CHECK: Duration = Duration::from_millis(100);

/// A subscription's counts.
#[pyclass(module = "mti_shm", frozen, get_all)]
#[derive(Debug, Clone, Copy)]
struct Stats {
    /// Samples delivered.
    received: u64,
    /// Samples known missed (gaps in `seq`).
    missed: u64,
    /// Driver sessions seen.
    sessions: u64,
    /// Samples dropped because their `seq` went backwards.
    backwards: u64,
    /// Samples withheld because a present value was not finite.
    invalid: u64,
}

#[pymethods]
impl Stats {
    fn __repr__(&self) -> String {
        format!(
            "Stats(received={}, missed={}, sessions={}, backwards={}, invalid={})",
            self.received, self.missed, self.sessions, self.backwards, self.invalid
        )
    }
}

fn stats_of<T: ImuSample>(s: &Subscription<T>) -> Stats {
    let s = s.stats();
    Stats {
        received: s.received,
        missed: s.missed,
        sessions: s.sessions,
        backwards: s.backwards,
        invalid: s.invalid,
    }
}

/// One raw sample (see `docs/consumers.md` for the fields and units).
#[pyclass(module = "mti_shm", frozen, get_all)]
#[derive(Debug, Clone)]
struct RawSample {
    seq: u64,
    session: u64,
    packet_counter: u64,
    sample_time_fine: u64,
    stamp_ns: u64,
    recv_ns: u64,
    publish_ns: u64,
    present: u32,
    status_word: u32,
    acc: (f64, f64, f64),
    gyr: (f64, f64, f64),
    mag: (f64, f64, f64),
    quat: (f64, f64, f64, f64),
    temperature: f64,
    /// Samples missed just before this one.
    missed_before: u64,
    /// This sample starts a new driver session.
    new_session: bool,
    /// Samples withheld as invalid just before this one.
    invalid_before: u64,
}

/// One filtered sample.
#[pyclass(module = "mti_shm", frozen, get_all)]
#[derive(Debug, Clone)]
struct FilteredSample {
    seq: u64,
    session: u64,
    stamp_ns: u64,
    recv_ns: u64,
    raw_publish_ns: u64,
    publish_ns: u64,
    algorithm: u32,
    flags: u32,
    present: u32,
    status_word: u32,
    acc: (f64, f64, f64),
    gyr: (f64, f64, f64),
    mag: (f64, f64, f64),
    temperature: f64,
    alpha: (f64, f64, f64, f64, f64, f64),
    r_hat: (f64, f64, f64, f64, f64, f64),
    noise_std: (f64, f64, f64, f64, f64, f64),
    smoothing_tau_s: (f64, f64, f64, f64, f64, f64),
    missed_before: u64,
    new_session: bool,
    invalid_before: u64,
}

fn t3(v: [f64; 3]) -> (f64, f64, f64) {
    (v[0], v[1], v[2])
}

fn t6(v: [f64; 6]) -> (f64, f64, f64, f64, f64, f64) {
    (v[0], v[1], v[2], v[3], v[4], v[5])
}

impl From<&Received<RawImuSample>> for RawSample {
    fn from(r: &Received<RawImuSample>) -> Self {
        let s: &RawImuSample = r;
        Self {
            seq: s.seq,
            session: s.session,
            packet_counter: s.packet_counter,
            sample_time_fine: s.sample_time_fine,
            stamp_ns: s.stamp_ns,
            recv_ns: s.recv_ns,
            publish_ns: s.publish_ns,
            present: s.present,
            status_word: s.status_word,
            acc: t3(s.acc),
            gyr: t3(s.gyr),
            mag: t3(s.mag),
            quat: (s.quat[0], s.quat[1], s.quat[2], s.quat[3]),
            temperature: s.temperature,
            missed_before: r.missed_before,
            new_session: r.new_session,
            invalid_before: r.invalid_before,
        }
    }
}

impl From<&Received<FilteredImuSample>> for FilteredSample {
    fn from(r: &Received<FilteredImuSample>) -> Self {
        let s: &FilteredImuSample = r;
        Self {
            seq: s.seq,
            session: s.session,
            stamp_ns: s.stamp_ns,
            recv_ns: s.recv_ns,
            raw_publish_ns: s.raw_publish_ns,
            publish_ns: s.publish_ns,
            algorithm: s.algorithm,
            flags: s.flags,
            present: s.present,
            status_word: s.status_word,
            acc: t3(s.acc),
            gyr: t3(s.gyr),
            mag: t3(s.mag),
            temperature: s.temperature,
            alpha: t6(s.alpha),
            r_hat: t6(s.r_hat),
            noise_std: t6(s.noise_std),
            smoothing_tau_s: t6(s.smoothing_tau_s),
            missed_before: r.missed_before,
            new_session: r.new_session,
            invalid_before: r.invalid_before,
        }
    }
}

#[pymethods]
impl RawSample {
    fn __repr__(&self) -> String {
        format!(
            "RawSample(seq={}, session={:#x}, acc={:?}, gyr={:?})",
            self.seq, self.session, self.acc, self.gyr
        )
    }
}

#[pymethods]
impl FilteredSample {
    fn __repr__(&self) -> String {
        format!(
            "FilteredSample(seq={}, session={:#x}, acc={:?}, gyr={:?})",
            self.seq, self.session, self.acc, self.gyr
        )
    }
}

/// A numpy dtype description (`{"names", "formats", "offsets", "itemsize"}`) of a sample
/// struct, from its fields' offsets in Rust.
fn dtype_spec<'py>(
    py: Python<'py>,
    fields: &[(&str, &str, usize)],
    itemsize: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("names", PyList::new(py, fields.iter().map(|f| f.0))?)?;
    d.set_item("formats", PyList::new(py, fields.iter().map(|f| f.1))?)?;
    d.set_item("offsets", PyList::new(py, fields.iter().map(|f| f.2))?)?;
    d.set_item("itemsize", itemsize)?;
    Ok(d)
}

macro_rules! fields {
    ($ty:ty; $($name:ident : $fmt:literal),* $(,)?) => {
        &[$((stringify!($name), $fmt, core::mem::offset_of!($ty, $name))),*]
    };
}

const RAW_FIELDS: &[(&str, &str, usize)] = fields!(RawImuSample;
    seq: "<u8", session: "<u8", packet_counter: "<u8", sample_time_fine: "<u8",
    stamp_ns: "<u8", recv_ns: "<u8", publish_ns: "<u8", present: "<u4", status_word: "<u4",
    acc: "(3,)<f8", gyr: "(3,)<f8", mag: "(3,)<f8", quat: "(4,)<f8", temperature: "<f8");

const FILTERED_FIELDS: &[(&str, &str, usize)] = fields!(FilteredImuSample;
    seq: "<u8", session: "<u8", stamp_ns: "<u8", recv_ns: "<u8", raw_publish_ns: "<u8",
    publish_ns: "<u8", algorithm: "<u4", flags: "<u4", present: "<u4", status_word: "<u4",
    acc: "(3,)<f8", gyr: "(3,)<f8", mag: "(3,)<f8", temperature: "<f8",
    alpha: "(6,)<f8", r_hat: "(6,)<f8", noise_std: "(6,)<f8", smoothing_tau_s: "(6,)<f8");

/// The samples as a numpy structured array (a copy; one record per sample, the
/// shared-memory layout).
fn to_numpy<'py, T: ImuSample>(
    py: Python<'py>,
    samples: &[T],
    fields: &[(&str, &str, usize)],
) -> PyResult<Bound<'py, PyAny>> {
    let size = std::mem::size_of::<T>();
    // SAFETY: T is a #[repr(C)] Copy struct without padding (checked by mti-schemas' layout
    // tests), so its bytes are initialised; the slice covers exactly the samples.
    let bytes = unsafe {
        std::slice::from_raw_parts(
            samples.as_ptr().cast::<u8>(),
            std::mem::size_of_val(samples),
        )
    };
    let numpy = py.import("numpy")?;
    let dtype = numpy.call_method1("dtype", (dtype_spec(py, fields, size)?,))?;
    let array = numpy.call_method1("frombuffer", (PyBytes::new(py, bytes), dtype))?;
    // frombuffer over bytes is read-only; a copy owns writable memory
    array.call_method0("copy")
}

/// Receives with the semantics of the Python API: `timeout=None` waits forever, `0` does not
/// wait, `t > 0` waits up to `t` seconds. Runs Python's signal handlers between waits.
fn recv_py<T: ImuSample>(
    py: Python<'_>,
    sub: &mut Subscription<T>,
    timeout: Option<f64>,
) -> PyResult<Option<Received<T>>> {
    let deadline = match timeout {
        None => None,
        Some(t) if t.is_nan() || t < 0.0 => {
            return Err(PyValueError::new_err(format!(
                "timeout must be None or >= 0 s, got {t}"
            )));
        }
        Some(0.0) => return sub.try_recv().map_err(err),
        Some(t) => Some(Instant::now() + Duration::try_from_secs_f64(t).unwrap_or(Duration::MAX)),
    };
    loop {
        let wait = match deadline {
            None => SIGNAL_CHECK,
            Some(d) => d
                .saturating_duration_since(Instant::now())
                .min(SIGNAL_CHECK),
        };
        if let Some(r) = sub.recv_timeout(wait).map_err(err)? {
            return Ok(Some(r));
        }
        py.check_signals()?;
        if deadline.is_some_and(|d| Instant::now() >= d) {
            return Ok(None);
        }
    }
}

fn state_name(s: mti_client::PublisherState) -> &'static str {
    match s {
        mti_client::PublisherState::Unknown => "unknown",
        mti_client::PublisherState::Up => "up",
        mti_client::PublisherState::Down => "down",
        mti_client::PublisherState::Dead => "dead",
    }
}

macro_rules! subscription_class {
    ($class:ident, $pyname:literal, $sample:ty, $pysample:ident, $fields:expr, $doc:literal) => {
        #[doc = $doc]
        #[pyclass(module = "mti_shm", name = $pyname, unsendable)]
        struct $class {
            sub: Subscription<$sample>,
        }

        #[pymethods]
        impl $class {
            /// The next sample: `timeout=None` waits forever, `0` returns at once, else waits
            /// up to `timeout` seconds; `None` when nothing arrived.
            #[pyo3(signature = (timeout = None))]
            fn recv(
                &mut self,
                py: Python<'_>,
                timeout: Option<f64>,
            ) -> PyResult<Option<$pysample>> {
                Ok(recv_py(py, &mut self.sub, timeout)?.map(|r| $pysample::from(&r)))
            }

            /// The next sample if one is queued, else `None`.
            fn try_recv(&mut self) -> PyResult<Option<$pysample>> {
                Ok(self
                    .sub
                    .try_recv()
                    .map_err(err)?
                    .map(|r| $pysample::from(&r)))
            }

            /// Every sample queued now, without waiting, as a numpy structured array (field
            /// names as in shared memory; `arr["gyr"]` is an `(n, 3)` array). Its accounting
            /// is in `stats()`.
            #[pyo3(signature = (max = None))]
            fn drain<'py>(
                &mut self,
                py: Python<'py>,
                max: Option<usize>,
            ) -> PyResult<Bound<'py, PyAny>> {
                let mut out: Vec<$sample> = Vec::new();
                let limit = max.unwrap_or(usize::MAX);
                while out.len() < limit {
                    match self.sub.try_recv().map_err(err)? {
                        Some(r) => out.push(*r),
                        None => break,
                    }
                }
                to_numpy(py, &out, $fields)
            }

            /// The loss accounting so far.
            fn stats(&self) -> Stats {
                stats_of(&self.sub)
            }

            /// The listener's file descriptor (for `select`/`selectors`/asyncio's
            /// `add_reader`). When readable, call `publisher_state()` (it clears the
            /// notifications), then `drain()` or `try_recv()` until empty.
            fn fileno(&self) -> i32 {
                self.sub.listener_fd()
            }

            /// Reads pending publisher notifications: `"unknown"`, `"up"`, `"down"` or
            /// `"dead"`.
            fn publisher_state(&mut self) -> PyResult<&'static str> {
                Ok(state_name(self.sub.publisher_state().map_err(err)?))
            }

            /// The iceoryx2 service name, `mti/<device>/<topic>`.
            #[getter]
            fn service_name(&self) -> String {
                self.sub.service_name().to_owned()
            }

            /// The numpy dtype `drain()` returns.
            #[staticmethod]
            fn dtype<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                let spec = dtype_spec(py, $fields, std::mem::size_of::<$sample>())?;
                py.import("numpy")?.call_method1("dtype", (spec,))
            }

            fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
                slf
            }

            fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<$pysample>> {
                self.recv(py, None)
            }
        }
    };
}

subscription_class!(
    RawSubscription,
    "RawSubscription",
    RawImuSample,
    RawSample,
    RAW_FIELDS,
    "A subscription to `mti/<device>/raw`."
);
subscription_class!(
    FilteredSubscription,
    "FilteredSubscription",
    FilteredImuSample,
    FilteredSample,
    FILTERED_FIELDS,
    "A subscription to `mti/<device>/filtered`."
);

/// A subscription to `mti/<device>/device`, the driver's device information.
#[pyclass(module = "mti_shm", unsendable)]
struct DeviceSubscription {
    sub: DeviceInfoSubscriber,
}

#[pymethods]
impl DeviceSubscription {
    /// The newest device information since the last call as a dict of strings (device_id,
    /// product_code, firmware, port, baud, rate, source …), or `None`.
    fn latest(&self) -> PyResult<Option<std::collections::BTreeMap<String, String>>> {
        let Some(info) = self
            .sub
            .latest()
            .map_err(|e| MtiError::new_err(e.to_string()))?
        else {
            return Ok(None);
        };
        info.metadata()
            .map(Some)
            .map_err(|e| MtiError::new_err(format!("device information: {e}")))
    }
}

/// A client of one device's topics in an iceoryx2 instance.
#[pyclass(module = "mti_shm", unsendable)]
struct Client {
    client: RustClient,
}

#[pymethods]
impl Client {
    /// A client of `device`; `prefix`/`root_path` select the iceoryx2 instance (the
    /// `[transport]` section; defaults `iox2_` and `/tmp/iceoryx2/`), `buffer_size` the
    /// subscription queue (1-4096 samples, default 256).
    #[new]
    #[pyo3(signature = (device = "imu0", prefix = None, root_path = None, buffer_size = None))]
    fn new(
        device: &str,
        prefix: Option<String>,
        root_path: Option<String>,
        buffer_size: Option<usize>,
    ) -> PyResult<Self> {
        let mut transport = TransportConfig::default();
        if let Some(p) = prefix {
            transport.prefix = p;
        }
        if let Some(r) = root_path {
            transport.root_path = r;
        }
        let mut config = ClientConfig::default();
        if let Some(b) = buffer_size {
            config.buffer_size = b;
        }
        let client = RustClient::with_config(device, &transport, &config).map_err(err)?;
        Ok(Self { client })
    }

    /// The device name.
    #[getter]
    fn device(&self) -> String {
        self.client.device().to_owned()
    }

    /// Subscribes to `mti/<device>/raw` (before or after the driver starts).
    fn subscribe_raw(&self) -> PyResult<RawSubscription> {
        Ok(RawSubscription {
            sub: self.client.subscribe_raw().map_err(err)?,
        })
    }

    /// Subscribes to `mti/<device>/filtered`.
    fn subscribe_filtered(&self) -> PyResult<FilteredSubscription> {
        Ok(FilteredSubscription {
            sub: self.client.subscribe_filtered().map_err(err)?,
        })
    }

    /// Subscribes to `mti/<device>/device`.
    fn subscribe_device(&self) -> PyResult<DeviceSubscription> {
        Ok(DeviceSubscription {
            sub: self.client.subscribe_device_info().map_err(err)?,
        })
    }
}

/// Consume mti-shm IMU topics from iceoryx2 shared memory.
#[pymodule]
fn mti_shm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Client>()?;
    m.add_class::<RawSubscription>()?;
    m.add_class::<FilteredSubscription>()?;
    m.add_class::<DeviceSubscription>()?;
    m.add_class::<RawSample>()?;
    m.add_class::<FilteredSample>()?;
    m.add_class::<Stats>()?;
    m.add("MtiError", m.py().get_type::<MtiError>())?;
    m.add("RAW_TYPE_NAME", "mti.RawImuSample.v1")?;
    m.add("FILTERED_TYPE_NAME", "mti.FilteredImuSample.v2")?;
    Ok(())
}
