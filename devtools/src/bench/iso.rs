//! An isolated iceoryx2 instance for one benchmark phase (unique prefix and root path, a
//! config file naming them), the child processes of that phase, and what `/proc` says about
//! them. Everything is removed when the instance is dropped.

use mti_schemas::config::TransportConfig;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why an [`Instance`] could not be made.
#[derive(Debug, Error)]
pub enum InstanceError {
    /// Its folder could not be created.
    #[error("creating {path}: {source}")]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Its config file could not be written.
    #[error("writing {path}: {source}")]
    WriteConfig {
        /// The config file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Why [`Instance::spawn`] could not start a child.
#[derive(Debug, Error)]
pub enum SpawnError {
    /// Its log file could not be created (or its handle duplicated for stdout).
    #[error("creating {path}: {source}")]
    Log {
        /// The log file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The program could not be started.
    #[error("starting {program}: {source}")]
    Start {
        /// The program.
        program: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// A child of a benchmark phase that failed, or did not exit in time.
#[derive(Debug, Error)]
pub enum ProcessError {
    /// Its status could not be read.
    #[error("waiting for {name}: {source}")]
    Wait {
        /// The child's program name.
        name: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// It exited with a failure.
    #[error("{name} exited with {status}: {log}")]
    Failed {
        /// The child's program name.
        name: String,
        /// Its exit status.
        status: ExitStatus,
        /// The last lines of its log.
        log: String,
    },
    /// It was still running when it should have exited.
    #[error("{name} still running after {timeout:?}: {log}")]
    StillRunning {
        /// The child's program name.
        name: String,
        /// How long it was given.
        timeout: Duration,
        /// The last lines of its log.
        log: String,
    },
}

/// Why a binary beside `mti-dev` could not be found.
#[derive(Debug, Error)]
pub enum SiblingError {
    /// The running executable is unknown.
    #[error("locating the mti-dev executable: {0}")]
    CurrentExe(#[source] std::io::Error),
    /// The binary is not there.
    #[error(
        "{name} not found beside {exe} (build: cargo build --release -p mti-devtools -p mti-driver -p mti-filter -p mti-bridge)"
    )]
    NotFound {
        /// The binary's name.
        name: String,
        /// The running `mti-dev`.
        exe: PathBuf,
    },
}

/// Why a process's CPU time or memory could not be read from `/proc`.
#[derive(Debug, Error)]
pub enum ProcReadError {
    /// The file could not be read (the process is gone).
    #[error("reading {path}: {source}")]
    Read {
        /// The `/proc` file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file does not have the expected form.
    #[error("{what} {path}")]
    Malformed {
        /// The `/proc` file.
        path: PathBuf,
        /// What is wrong with it: `malformed`, `short`, `no VmRSS in`.
        what: &'static str,
    },
}

/// Why a process could not be restricted to some CPUs.
#[derive(Debug, Error)]
#[error("sched_setaffinity({pid}, {cpus:?}): {source}")]
pub struct PinError {
    /// The process (0: the calling thread).
    pub pid: u32,
    /// The CPUs asked for.
    pub cpus: Vec<usize>,
    /// The OS error.
    pub source: std::io::Error,
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// One isolated instance: a temporary folder holding the config file, iceoryx2's root path
/// and the processes' logs.
pub(crate) struct Instance {
    /// The instance's `[transport]`.
    pub transport: TransportConfig,
    /// The config file (`[transport]` plus the extra TOML given).
    pub config_path: PathBuf,
    dir: PathBuf,
    children: Vec<Proc>,
}

impl Instance {
    /// A fresh instance under the system's temporary folder; `extra_toml` is appended to its
    /// config file.
    pub(crate) fn new(extra_toml: &str) -> Result<Self, InstanceError> {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        let dir = std::env::temp_dir().join(format!("mti-bench-{pid}-{n}"));
        std::fs::create_dir_all(&dir).map_err(|source| InstanceError::CreateDir {
            path: dir.clone(),
            source,
        })?;
        let transport = TransportConfig {
            prefix: format!("mtib{pid}x{n}_"),
            root_path: format!("{}/", dir.join("iox2").display()),
        };
        let config_path = dir.join("mti.toml");
        std::fs::write(
            &config_path,
            format!(
                "[transport]\nprefix = \"{}\"\nroot_path = \"{}\"\n{extra_toml}",
                transport.prefix, transport.root_path
            ),
        )
        .map_err(|source| InstanceError::WriteConfig {
            path: config_path.clone(),
            source,
        })?;
        Ok(Self {
            transport,
            config_path,
            dir,
            children: Vec::new(),
        })
    }

    /// The instance's folder.
    pub(crate) fn dir(&self) -> &Path {
        &self.dir
    }

    /// Starts `program` with `--config <this instance>` followed by `args`; its output goes
    /// to a log file in the instance's folder. Returns its index for [`Self::proc`].
    pub(crate) fn spawn(&mut self, program: &Path, args: &[&str]) -> Result<usize, SpawnError> {
        let name = program
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "child".to_owned());
        let log = self.dir.join(format!("{name}-{}.log", self.children.len()));
        let log_error = |source: std::io::Error| SpawnError::Log {
            path: log.clone(),
            source,
        };
        let file = std::fs::File::create(&log).map_err(log_error)?;
        let stdout = file.try_clone().map_err(log_error)?;
        let child = Command::new(program)
            .arg("--config")
            .arg(&self.config_path)
            .args(args)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(file)
            .spawn()
            .map_err(|source| SpawnError::Start {
                program: program.to_owned(),
                source,
            })?;
        self.children.push(Proc {
            child: Some(child),
            log,
            name,
        });
        Ok(self.children.len() - 1)
    }

    /// A child started by [`Self::spawn`].
    pub(crate) fn proc(&mut self, index: usize) -> &mut Proc {
        &mut self.children[index]
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        for c in &mut self.children {
            c.stop();
        }
        self.children.clear();
        if std::env::var_os("MTI_BENCH_KEEP_LOGS").is_some() {
            // Debugging aid: keep the logs and config, drop only iceoryx2's files.
            let _ = std::fs::remove_dir_all(self.dir.join("iox2"));
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                if e.file_name()
                    .to_string_lossy()
                    .starts_with(&self.transport.prefix)
                {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

/// A child process of a benchmark phase.
pub(crate) struct Proc {
    child: Option<Child>,
    log: PathBuf,
    name: String,
}

impl Proc {
    /// Its pid (0 once reaped).
    pub(crate) fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, |c| c.id())
    }

    /// Waits up to `timeout` for it to exit by itself; an error names the process, its exit
    /// status and the end of its log if it failed or did not exit.
    pub(crate) fn wait_success(&mut self, timeout: Duration) -> Result<(), ProcessError> {
        let deadline = Instant::now() + timeout;
        loop {
            let Some(status) = self.try_wait()? else {
                return Ok(());
            };
            if let Some(status) = status {
                return self.check_status(status);
            }
            if Instant::now() >= deadline {
                return Err(ProcessError::StillRunning {
                    name: self.name.clone(),
                    timeout,
                    log: self.log_tail(),
                });
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Fails if the process has exited with a failure (a clean exit is fine).
    pub(crate) fn ensure_running(&mut self) -> Result<(), ProcessError> {
        match self.try_wait()? {
            Some(Some(status)) => self.check_status(status),
            _ => Ok(()),
        }
    }

    /// `None` once reaped; else its exit status if it has exited (it is reaped then).
    fn try_wait(&mut self) -> Result<Option<Option<ExitStatus>>, ProcessError> {
        let Some(child) = self.child.as_mut() else {
            return Ok(None);
        };
        let status = child.try_wait().map_err(|source| ProcessError::Wait {
            name: self.name.clone(),
            source,
        })?;
        if status.is_some() {
            self.child = None;
        }
        Ok(Some(status))
    }

    /// An error naming the process and the end of its log unless `status` is a success.
    fn check_status(&self, status: ExitStatus) -> Result<(), ProcessError> {
        if status.success() {
            return Ok(());
        }
        Err(ProcessError::Failed {
            name: self.name.clone(),
            status,
            log: self.log_tail(),
        })
    }

    /// The last lines of its log.
    pub(crate) fn log_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(8)..].join("\n")
    }

    /// SIGTERM, a second to exit cleanly, then SIGKILL.
    pub(crate) fn stop(&mut self) {
        let Some(mut child) = self.child.take() else {
            return;
        };
        // SAFETY: kill only sends a signal to our own child's pid.
        unsafe {
            libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
        }
        let deadline = Instant::now() + Duration::from_secs(2);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = child.kill();
        let _ = child.wait();
    }
}

/// A binary beside the running `mti-dev`.
pub(crate) fn sibling(name: &str) -> Result<PathBuf, SiblingError> {
    let exe = current_exe()?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    let path = dir.join(name);
    if !path.exists() {
        return Err(SiblingError::NotFound {
            name: name.to_owned(),
            exe,
        });
    }
    Ok(path)
}

/// The running `mti-dev` (which the baseline roles re-execute).
pub(crate) fn current_exe() -> Result<PathBuf, SiblingError> {
    std::env::current_exe().map_err(SiblingError::CurrentExe)
}

/// CPU time a process has used, ns: the sum of `/proc/<pid>/task/*/schedstat` (ns precision);
/// `utime + stime` of `/proc/<pid>/stat` (tick precision) where schedstat is missing.
pub(crate) fn cpu_ns(pid: u32) -> Result<u64, ProcReadError> {
    let mut total = 0u64;
    let mut found = false;
    if let Ok(rd) = std::fs::read_dir(format!("/proc/{pid}/task")) {
        for t in rd.flatten() {
            if let Ok(text) = std::fs::read_to_string(t.path().join("schedstat"))
                && let Some(ns) = text
                    .split_whitespace()
                    .next()
                    .and_then(|v| v.parse::<u64>().ok())
            {
                total += ns;
                found = true;
            }
        }
    }
    if found {
        return Ok(total);
    }
    let path = PathBuf::from(format!("/proc/{pid}/stat"));
    let stat = std::fs::read_to_string(&path).map_err(|source| ProcReadError::Read {
        path: path.clone(),
        source,
    })?;
    let malformed = |what| ProcReadError::Malformed {
        path: path.clone(),
        what,
    };
    let rest = stat
        .rsplit_once(')')
        .map(|(_, r)| r)
        .ok_or_else(|| malformed("malformed"))?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // fields[0] is the state (field 3); utime and stime are fields 14 and 15.
    let ticks: u64 = fields
        .get(11..13)
        .ok_or_else(|| malformed("short"))?
        .iter()
        .map(|v| v.parse::<u64>().unwrap_or(0))
        .sum();
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    Ok(ticks * 1_000_000_000 / hz)
}

/// Resident memory of a process, MiB (`VmRSS` of `/proc/<pid>/status`).
pub(crate) fn rss_mib(pid: u32) -> Result<f64, ProcReadError> {
    let path = PathBuf::from(format!("/proc/{pid}/status"));
    let status = std::fs::read_to_string(&path).map_err(|source| ProcReadError::Read {
        path: path.clone(),
        source,
    })?;
    let kib = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse::<f64>().ok())
        .ok_or(ProcReadError::Malformed {
            path,
            what: "no VmRSS in",
        })?;
    Ok(kib / 1024.0)
}

/// The CPUs this process may run on.
pub(crate) fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity fills it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Restricts process `pid` (0: this process' calling thread) to `cpus`.
pub(crate) fn pin(pid: u32, cpus: &[usize]) -> Result<(), PinError> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays within CPU_SETSIZE;
    // sched_setaffinity only reads it.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(
            pid as libc::pid_t,
            std::mem::size_of::<libc::cpu_set_t>(),
            &set,
        )
    };
    if rc != 0 {
        return Err(PinError {
            pid,
            cpus: cpus.to_vec(),
            source: std::io::Error::last_os_error(),
        });
    }
    Ok(())
}
