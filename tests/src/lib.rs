//! Harness for the multi-process integration tests: an isolated iceoryx2 instance per test
//! (unique prefix and root path, removed afterwards), and child processes of the real
//! binaries that are killed when the test ends. [`serial`]: the emulator + serial driver
//! runs of the serial tests; [`fault_client`]: the typed records of `mti-fault-client`.

pub mod fault_client;
pub mod serial;

use mti_client::{Client, ClientError};
use mti_schemas::config::TransportConfig;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why an [`Instance`] could not be made.
#[derive(Debug, Error)]
pub enum InstanceError {
    /// The temporary folder could not be created.
    #[error("creating the instance's temporary folder: {0}")]
    TempDir(#[source] std::io::Error),
    /// The config file could not be written.
    #[error("writing the instance's config file {path}: {source}")]
    Config {
        /// The config file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Why [`Instance::spawn`] could not start a binary.
#[derive(Debug, Error)]
pub enum SpawnError {
    /// The log file could not be created (or its handle duplicated for stdout).
    #[error("creating the log file {path}: {source}")]
    Log {
        /// The log file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The binary could not be started.
    #[error("starting {program}: {source}")]
    Start {
        /// The binary.
        program: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Why [`Proc::wait_exit`] has no exit code.
#[derive(Debug, Error)]
pub enum WaitError {
    /// The process was reaped by an earlier wait.
    #[error("already reaped")]
    AlreadyReaped,
    /// Its status could not be read.
    #[error("waiting for pid {pid}: {source}")]
    Wait {
        /// The pid.
        pid: u32,
        /// The I/O error.
        source: std::io::Error,
    },
    /// It did not exit in time.
    #[error("pid {pid} still running after {timeout:?}")]
    Timeout {
        /// The pid.
        pid: u32,
        /// How long it was given.
        timeout: Duration,
    },
}

/// Why [`record_sim`] made no recording.
#[derive(Debug, Error)]
pub enum RecordSimError {
    /// `mti-driver` could not be run.
    #[error("running {program}: {source}")]
    Start {
        /// The binary.
        program: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// `mti-driver --record` failed.
    #[error("mti-driver --record failed: {stderr}")]
    Failed {
        /// Its exit status.
        status: ExitStatus,
        /// What it wrote to stderr.
        stderr: String,
    },
}

/// Where the workspace's binaries are: beside the test executable's `deps/` folder.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    let dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .map(Path::to_path_buf)
        .unwrap_or_default();
    dir.join(name)
}

/// One isolated iceoryx2 instance and its config file.
pub struct Instance {
    /// The `[transport]` of the instance.
    pub transport: TransportConfig,
    /// A config file with that `[transport]` (plus any extra TOML given).
    pub config_path: PathBuf,
    dir: tempfile::TempDir,
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

impl Instance {
    /// A fresh instance; `extra_toml` is appended to the config file.
    pub fn new(extra_toml: &str) -> Result<Self, InstanceError> {
        let dir = tempfile::tempdir().map_err(InstanceError::TempDir)?;
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let prefix = format!("mtit{}x{}_", std::process::id(), n);
        let root = dir.path().join("iox2");
        let transport = TransportConfig {
            prefix,
            root_path: format!("{}/", root.display()),
        };
        let config_path = dir.path().join("mti.toml");
        std::fs::write(
            &config_path,
            format!(
                "[transport]\nprefix = \"{}\"\nroot_path = \"{}\"\n{extra_toml}",
                transport.prefix, transport.root_path
            ),
        )
        .map_err(|source| InstanceError::Config {
            path: config_path.clone(),
            source,
        })?;
        Ok(Self {
            transport,
            config_path,
            dir,
        })
    }

    /// The instance's temporary folder.
    pub fn dir(&self) -> &Path {
        self.dir.path()
    }

    /// A client of `imu0` in this instance.
    pub fn client(&self) -> Result<Client, ClientError> {
        Client::new("imu0", &self.transport)
    }

    /// Starts a binary with `--config <this instance>` and `args`.
    pub fn spawn(&self, name: &str, args: &[&str]) -> Result<Proc, SpawnError> {
        let log = self.dir.path().join(format!(
            "{name}-{}.log",
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let log_error = |source: std::io::Error| SpawnError::Log {
            path: log.clone(),
            source,
        };
        let file = std::fs::File::create(&log).map_err(log_error)?;
        let stdout = file.try_clone().map_err(log_error)?;
        let program = bin(name);
        let child = Command::new(&program)
            .arg("--config")
            .arg(&self.config_path)
            .args(args)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(file)
            .spawn()
            .map_err(|source| SpawnError::Start { program, source })?;
        Ok(Proc {
            child: Some(child),
            log,
        })
    }

    /// Files of this instance in `/dev/shm`, other than iceoryx2's per-prefix management
    /// segment.
    pub fn shm_files(&self) -> Vec<String> {
        list_prefixed("/dev/shm", &self.transport.prefix)
            .into_iter()
            .filter(|f| !f.ends_with(".global_mgmt"))
            .collect()
    }

    /// Files (not folders) under the instance's root path.
    pub fn root_files(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        walk(Path::new(&self.transport.root_path), &mut out);
        out
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        for f in list_prefixed("/dev/shm", &self.transport.prefix) {
            let _ = std::fs::remove_file(Path::new("/dev/shm").join(f));
        }
    }
}

fn list_prefixed(dir: &str, prefix: &str) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(prefix))
                .collect()
        })
        .unwrap_or_default()
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.push(p);
            }
        }
    }
}

/// A child process, killed (SIGKILL) if still running when dropped.
pub struct Proc {
    child: Option<Child>,
    /// Its combined stdout and stderr.
    pub log: PathBuf,
}

impl Proc {
    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, |c| c.id())
    }

    /// Sends a signal.
    pub fn signal(&self, sig: i32) {
        // SAFETY: kill only sends a signal to our own child's pid.
        unsafe {
            libc::kill(self.pid() as libc::pid_t, sig);
        }
    }

    /// Waits up to `timeout` for the exit; returns the exit code (None: killed by a signal),
    /// or an error on timeout.
    pub fn wait_exit(&mut self, timeout: Duration) -> Result<Option<i32>, WaitError> {
        let deadline = Instant::now() + timeout;
        let Some(child) = self.child.as_mut() else {
            return Err(WaitError::AlreadyReaped);
        };
        let pid = child.id();
        loop {
            if let Some(status) = child
                .try_wait()
                .map_err(|source| WaitError::Wait { pid, source })?
            {
                self.child = None;
                return Ok(status.code());
            }
            if Instant::now() >= deadline {
                return Err(WaitError::Timeout { pid, timeout });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// The log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// True while a process with this pid exists (and is not a zombie).
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

/// The direct children of a process, from `/proc/<pid>/task/*/children`.
pub fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(format!("/proc/{pid}/task")) {
        for t in rd.flatten() {
            if let Ok(text) = std::fs::read_to_string(t.path().join("children")) {
                out.extend(
                    text.split_whitespace()
                        .filter_map(|p| p.parse::<u32>().ok()),
                );
            }
        }
    }
    out
}

/// The executable name of a process.
pub fn comm(pid: u32) -> String {
    std::fs::read_to_string(format!("/proc/{pid}/comm"))
        .unwrap_or_default()
        .trim()
        .to_owned()
}

/// Records `count` simulated samples at `rate` Hz (seed 5, plus `extra` driver arguments)
/// with the real `mti-driver --record`, paced in real time.
pub fn record_sim(
    inst: &Instance,
    path: &Path,
    rate: u32,
    count: u32,
    extra: &[&str],
) -> Result<(), RecordSimError> {
    let program = bin("mti-driver");
    let out = Command::new(&program)
        .arg("--config")
        .arg(&inst.config_path)
        .args([
            "--rate",
            &rate.to_string(),
            "--count",
            &count.to_string(),
            "--seed",
            "5",
        ])
        .args(extra)
        .arg("--record")
        .arg(path)
        .output()
        .map_err(|source| RecordSimError::Start { program, source })?;
    if !out.status.success() {
        return Err(RecordSimError::Failed {
            status: out.status,
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        });
    }
    Ok(())
}

/// The child of `parent` whose executable name is `name`, if one runs.
pub fn child_named(parent: u32, name: &str) -> Option<u32> {
    children_of(parent)
        .into_iter()
        .find(|p| comm(*p) == name && alive(*p))
}

/// Reads a growing log file line by line: each call returns the complete lines (ending in
/// `\n`) written since the last call; a partly written last line waits for its end.
pub struct LogTail {
    path: PathBuf,
    offset: u64,
    partial: String,
}

impl LogTail {
    /// Follows `path` from its start.
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            offset: 0,
            partial: String::new(),
        }
    }

    /// The complete lines added since the last call.
    pub fn lines(&mut self) -> Vec<String> {
        use std::io::{Read, Seek, SeekFrom};
        let mut buf = Vec::new();
        if let Ok(mut f) = std::fs::File::open(&self.path)
            && f.seek(SeekFrom::Start(self.offset)).is_ok()
        {
            let _ = f.read_to_end(&mut buf);
        }
        self.offset += buf.len() as u64;
        self.partial.push_str(&String::from_utf8_lossy(&buf));
        let mut out = Vec::new();
        while let Some(i) = self.partial.find('\n') {
            out.push(self.partial[..i].to_owned());
            self.partial.drain(..=i);
        }
        out
    }
}

/// A small deterministic random generator (SplitMix64) for fault schedules: the same seed
/// gives the same schedule.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A number in `0..n` (`n` > 0).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }

    /// A duration uniformly in `[lo, hi)`.
    pub fn duration(&mut self, lo: Duration, hi: Duration) -> Duration {
        let span = hi.saturating_sub(lo).as_micros().max(1) as u64;
        lo + Duration::from_micros(self.below(span))
    }
}
