//! Harness for the multi-process integration tests: an isolated iceoryx2 instance per test
//! (unique prefix and root path, removed afterwards), and child processes of the real
//! binaries that are killed when the test ends. [`serial`]: the emulator + serial driver
//! runs of the serial tests; [`fault_client`]: the typed records of `mti-fault-client`.

pub mod fault_client;
pub mod serial;

use anyhow::{Context, Result, bail};
use mti_client::Client;
use mti_schemas::config::TransportConfig;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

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
    pub fn new(extra_toml: &str) -> Result<Self> {
        let dir = tempfile::tempdir()?;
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
        )?;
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
    pub fn client(&self) -> Result<Client> {
        Ok(Client::new("imu0", &self.transport)?)
    }

    /// Starts a binary with `--config <this instance>` and `args`.
    pub fn spawn(&self, name: &str, args: &[&str]) -> Result<Proc> {
        let log = self.dir.path().join(format!(
            "{name}-{}.log",
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let file = std::fs::File::create(&log)?;
        let child = Command::new(bin(name))
            .arg("--config")
            .arg(&self.config_path)
            .args(args)
            .stdin(Stdio::null())
            .stdout(file.try_clone()?)
            .stderr(file)
            .spawn()
            .with_context(|| format!("starting {}", bin(name).display()))?;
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
    pub fn wait_exit(&mut self, timeout: Duration) -> Result<Option<i32>> {
        let deadline = Instant::now() + timeout;
        let Some(child) = self.child.as_mut() else {
            bail!("already reaped")
        };
        loop {
            if let Some(status) = child.try_wait()? {
                self.child = None;
                return Ok(status.code());
            }
            if Instant::now() >= deadline {
                bail!("pid {} still running after {timeout:?}", child.id());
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
) -> Result<()> {
    let out = Command::new(bin("mti-driver"))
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
        .output()?;
    if !out.status.success() {
        bail!(
            "mti-driver --record failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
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
