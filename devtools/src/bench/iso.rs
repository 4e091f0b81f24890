//! An isolated iceoryx2 instance for one benchmark phase (unique prefix and root path, a
//! config file naming them), the child processes of that phase, and what `/proc` says about
//! them. Everything is removed when the instance is dropped.

use anyhow::{Context, Result, bail};
use mti_schemas::config::TransportConfig;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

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
    pub(crate) fn new(extra_toml: &str) -> Result<Self> {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        let dir = std::env::temp_dir().join(format!("mti-bench-{pid}-{n}"));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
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
        .with_context(|| format!("writing {}", config_path.display()))?;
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
    pub(crate) fn spawn(&mut self, program: &Path, args: &[&str]) -> Result<usize> {
        let name = program
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "child".to_owned());
        let log = self.dir.join(format!("{name}-{}.log", self.children.len()));
        let file =
            std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let child = Command::new(program)
            .arg("--config")
            .arg(&self.config_path)
            .args(args)
            .stdin(Stdio::null())
            .stdout(file.try_clone()?)
            .stderr(file)
            .spawn()
            .with_context(|| format!("starting {}", program.display()))?;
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
    pub(crate) fn wait_success(&mut self, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        let Some(child) = self.child.as_mut() else {
            return Ok(());
        };
        loop {
            if let Some(status) = child.try_wait()? {
                self.child = None;
                if !status.success() {
                    bail!("{} exited with {status}: {}", self.name, self.log_tail());
                }
                return Ok(());
            }
            if Instant::now() >= deadline {
                bail!(
                    "{} still running after {timeout:?}: {}",
                    self.name,
                    self.log_tail()
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Fails if the process has exited with a failure (a clean exit is fine).
    pub(crate) fn ensure_running(&mut self) -> Result<()> {
        if let Some(child) = self.child.as_mut()
            && let Some(status) = child.try_wait()?
        {
            self.child = None;
            if !status.success() {
                bail!("{} exited with {status}: {}", self.name, self.log_tail());
            }
        }
        Ok(())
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
pub(crate) fn sibling(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the mti-dev executable")?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    let path = dir.join(name);
    if !path.exists() {
        bail!(
            "{name} not found beside {} (build: cargo build --release -p mti-devtools -p mti-driver -p mti-filter -p mti-bridge)",
            exe.display()
        );
    }
    Ok(path)
}

/// CPU time a process has used, ns: the sum of `/proc/<pid>/task/*/schedstat` (ns precision);
/// `utime + stime` of `/proc/<pid>/stat` (tick precision) where schedstat is missing.
pub(crate) fn cpu_ns(pid: u32) -> Result<u64> {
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
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .with_context(|| format!("reading /proc/{pid}/stat"))?;
    let rest = stat
        .rsplit_once(')')
        .map(|(_, r)| r)
        .context("malformed /proc/<pid>/stat")?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // fields[0] is the state (field 3); utime and stime are fields 14 and 15.
    let ticks: u64 = fields
        .get(11..13)
        .context("short /proc/<pid>/stat")?
        .iter()
        .map(|v| v.parse::<u64>().unwrap_or(0))
        .sum();
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    Ok(ticks * 1_000_000_000 / hz)
}

/// Resident memory of a process, MiB (`VmRSS` of `/proc/<pid>/status`).
pub(crate) fn rss_mib(pid: u32) -> Result<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .with_context(|| format!("reading /proc/{pid}/status"))?;
    let kib = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse::<f64>().ok())
        .context("no VmRSS in /proc/<pid>/status")?;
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
pub(crate) fn pin(pid: u32, cpus: &[usize]) -> Result<()> {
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
        bail!(
            "sched_setaffinity({pid}, {cpus:?}): {}",
            std::io::Error::last_os_error()
        );
    }
    Ok(())
}
