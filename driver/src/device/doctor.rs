//! `mti doctor`: what stands between a plugged-in MTi and a running driver on this host, each
//! problem with its fix. The checks read a filesystem root (`/`, or a fake tree in tests):
//! the USB serial ports in sysfs with their kernel driver and latency timer, the kernel module,
//! the device node and whether the user may open it, ModemManager, the udev rule and the
//! stable names; [`probe`] then asks the device itself over the port.
//!
//! Principal types: [`Finding`] (one check's verdict), [`User`] (whose permissions count),
//! [`examine`] (all checks of a root).

use super::control::Connection;
use super::port::XSENS_VID;
use serde::Serialize;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// The USB product ids of Xsens' FTDI-based parts (driver `ftdi_sio`, which has a latency
/// timer): Awinda station and dongle, MTw, the MT development board, the MTi USB converter
/// and the USB-serial converter cable. Other Xsens ids are served by `xsens_mt`.
pub const XSENS_FTDI_PIDS: [u16; 6] = [0x0101, 0x0102, 0x0200, 0x0300, 0x0301, 0xD00D];

/// Where the shipped udev rule is installed by hand or by the package.
pub const UDEV_RULE_PATHS: [&str; 3] = [
    "etc/udev/rules.d/99-mti-shm.rules",
    "usr/lib/udev/rules.d/99-mti-shm.rules",
    "lib/udev/rules.d/99-mti-shm.rules",
];

/// What a check is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Check {
    /// Whether an Xsens device is plugged in and has a serial port.
    Device,
    /// The kernel module its port needs (`xsens_mt` or `ftdi_sio`).
    Module,
    /// The device node in `/dev`.
    Node,
    /// Whether the user may read and write the node.
    Permission,
    /// ModemManager, which probes new serial ports.
    ModemManager,
    /// The FTDI converter's latency timer (burst period), ms.
    LatencyTimer,
    /// The shipped udev rule.
    UdevRule,
    /// A name that survives replugging (`/dev/serial/by-id`, `/dev/mti`).
    StableName,
    /// Whether an Xsens device answers on the port.
    Answer,
}

/// How a check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Nothing to do.
    Ok,
    /// Works, but worse than it could (bursts, names that change, a port held for 20 s).
    Warn,
    /// The driver will not work until this is fixed.
    Problem,
}

/// One check's verdict.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Finding {
    /// What was checked.
    pub check: Check,
    /// How it came out.
    pub status: Status,
    /// The port it is about, as the user names it (`/dev/ttyUSB0`), if any.
    pub port: Option<String>,
    /// What was found.
    pub what: String,
    /// What to do about it (for warnings and problems).
    pub fix: Option<String>,
}

impl Finding {
    fn new(check: Check, status: Status, port: Option<&str>, what: String) -> Self {
        Self {
            check,
            status,
            port: port.map(str::to_owned),
            what,
            fix: None,
        }
    }

    fn fix(mut self, fix: impl Into<String>) -> Self {
        self.fix = Some(fix.into());
        self
    }
}

/// Whose permissions count: a uid and its groups (the process's own by [`User::current`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct User {
    /// Effective user id.
    pub uid: u32,
    /// Effective and supplementary group ids.
    pub gids: Vec<u32>,
}

impl User {
    /// The calling process's effective uid, gid and supplementary groups.
    pub fn current() -> Self {
        // SAFETY: geteuid and getegid have no preconditions and cannot fail.
        let (uid, gid) = unsafe { (libc::geteuid(), libc::getegid()) };
        let mut gids = vec![gid];
        let mut buf = [0 as libc::gid_t; 256];
        // SAFETY: buf has room for 256 gids, the size passed; getgroups writes at most that.
        let n = unsafe { libc::getgroups(buf.len() as libc::c_int, buf.as_mut_ptr()) };
        if let Ok(n) = usize::try_from(n) {
            gids.extend(buf.iter().take(n).copied());
        }
        gids.sort_unstable();
        gids.dedup();
        Self { uid, gids }
    }

    /// The user `name` as `root`'s `/etc/passwd` and `/etc/group` describe it (primary group
    /// and every group that lists it): whose access to check when the doctor runs as another
    /// user (`sudo mti doctor --user alice`). `None` if there is no such user.
    pub fn named(root: &Path, name: &str) -> Option<Self> {
        let passwd = std::fs::read_to_string(under(root, "/etc/passwd")).ok()?;
        let (uid, gid) = passwd.lines().find_map(|l| {
            let f: Vec<&str> = l.split(':').collect();
            match f.as_slice() {
                [n, _, uid, gid, ..] if *n == name => Some((uid.parse().ok()?, gid.parse().ok()?)),
                _ => None,
            }
        })?;
        let mut gids = vec![gid];
        let groups = std::fs::read_to_string(under(root, "/etc/group")).unwrap_or_default();
        for l in groups.lines() {
            let f: Vec<&str> = l.split(':').collect();
            if let [_, _, id, members, ..] = f.as_slice()
                && members.split(',').any(|m| m == name)
                && let Ok(id) = id.parse()
            {
                gids.push(id);
            }
        }
        gids.sort_unstable();
        gids.dedup();
        Some(Self { uid, gids })
    }

    /// Whether a node of `mode`, owned by `owner`:`group`, can be opened for read and write.
    pub fn can_read_write(&self, mode: u32, owner: u32, group: u32) -> bool {
        self.uid == 0
            || (owner == self.uid && mode & 0o600 == 0o600)
            || (self.gids.contains(&group) && mode & 0o060 == 0o060)
            || mode & 0o006 == 0o006
    }
}

/// One USB serial port found in sysfs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UsbPort {
    /// Kernel name, e.g. `ttyUSB0`.
    pub tty: String,
    /// USB vendor and product id.
    pub vid: u16,
    /// USB product id.
    pub pid: u16,
    /// The kernel driver bound to the port (`xsens_mt`, `ftdi_sio` …), if any.
    pub driver: Option<String>,
    /// The latency timer, ms, for drivers that have one.
    pub latency_timer_ms: Option<u32>,
    /// The USB serial number, if the device has one.
    pub serial: Option<String>,
}

impl UsbPort {
    /// The node path as the user names it.
    pub fn dev_path(&self) -> String {
        format!("/dev/{}", self.tty)
    }

    /// Whether this is an Xsens port.
    pub fn is_xsens(&self) -> bool {
        self.vid == XSENS_VID
    }
}

fn read_trim(p: &Path) -> Option<String> {
    std::fs::read_to_string(p).ok().map(|s| s.trim().to_owned())
}

fn read_hex(p: &Path) -> Option<u16> {
    u16::from_str_radix(&read_trim(p)?, 16).ok()
}

/// `root` joined with an absolute path of the host (`/dev/x` → `root/dev/x`).
fn under(root: &Path, abs: &str) -> PathBuf {
    root.join(abs.trim_start_matches('/'))
}

/// The USB serial ports (`ttyUSB*`, `ttyACM*`) of `root`'s sysfs.
pub fn usb_ports(root: &Path) -> Vec<UsbPort> {
    let Ok(entries) = std::fs::read_dir(under(root, "/sys/class/tty")) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for e in entries.flatten() {
        let tty = e.file_name().to_string_lossy().into_owned();
        if !(tty.starts_with("ttyUSB") || tty.starts_with("ttyACM")) {
            continue;
        }
        // `device` is the port's device folder; the USB device with idVendor is above it.
        let Ok(device) = std::fs::canonicalize(e.path().join("device")) else {
            continue;
        };
        let driver = std::fs::read_link(device.join("driver"))
            .ok()
            .and_then(|l| l.file_name().map(|n| n.to_string_lossy().into_owned()));
        let latency_timer_ms =
            read_trim(&device.join("latency_timer")).and_then(|s| s.parse().ok());
        let usb = device
            .ancestors()
            .take(6)
            .find(|d| d.join("idVendor").is_file());
        let Some(usb) = usb else { continue };
        let (Some(vid), Some(pid)) = (
            read_hex(&usb.join("idVendor")),
            read_hex(&usb.join("idProduct")),
        ) else {
            continue;
        };
        out.push(UsbPort {
            tty,
            vid,
            pid,
            driver,
            latency_timer_ms,
            serial: read_trim(&usb.join("serial")),
        });
    }
    out.sort_by(|a, b| a.tty.cmp(&b.tty));
    out
}

/// The Xsens USB devices plugged in (vendor 0x2639 in `root`'s `/sys/bus/usb/devices`), as
/// (folder name, product id).
fn xsens_usb_devices(root: &Path) -> Vec<(String, u16)> {
    let Ok(entries) = std::fs::read_dir(under(root, "/sys/bus/usb/devices")) else {
        return Vec::new();
    };
    let mut out: Vec<(String, u16)> = entries
        .flatten()
        .filter(|e| read_hex(&e.path().join("idVendor")) == Some(XSENS_VID))
        .filter_map(|e| {
            let pid = read_hex(&e.path().join("idProduct"))?;
            Some((e.file_name().to_string_lossy().into_owned(), pid))
        })
        .collect();
    out.sort();
    out
}

/// The kernel module an Xsens USB product id needs.
pub fn module_for(pid: u16) -> &'static str {
    if XSENS_FTDI_PIDS.contains(&pid) {
        "ftdi_sio"
    } else {
        "xsens_mt"
    }
}

/// Whether a process named ModemManager runs under `root`'s `/proc`.
fn modem_manager_runs(root: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(under(root, "/proc")) else {
        return false;
    };
    entries.flatten().any(|e| {
        e.file_name()
            .to_string_lossy()
            .bytes()
            .all(|b| b.is_ascii_digit())
            && read_trim(&e.path().join("comm")).as_deref() == Some("ModemManager")
    })
}

/// The name of group `gid` in `root`'s `/etc/group`, and whether `uid`'s user is listed in it.
fn group_of(root: &Path, gid: u32) -> Option<(String, Vec<String>)> {
    let text = std::fs::read_to_string(under(root, "/etc/group")).ok()?;
    text.lines().find_map(|l| {
        let mut f = l.split(':');
        let name = f.next()?;
        let _pw = f.next()?;
        let id: u32 = f.next()?.parse().ok()?;
        let members = f.next().unwrap_or("");
        (id == gid).then(|| {
            (
                name.to_owned(),
                members
                    .split(',')
                    .filter(|m| !m.is_empty())
                    .map(str::to_owned)
                    .collect(),
            )
        })
    })
}

/// The user name of `uid` in `root`'s `/etc/passwd`.
fn user_name(root: &Path, uid: u32) -> Option<String> {
    let text = std::fs::read_to_string(under(root, "/etc/passwd")).ok()?;
    text.lines().find_map(|l| {
        let mut f = l.split(':');
        let name = f.next()?;
        let _pw = f.next()?;
        let id: u32 = f.next()?.parse().ok()?;
        (id == uid).then(|| name.to_owned())
    })
}

/// The names under `root`'s `dir` (`/dev/serial/by-id`, `/dev/mti`) that link to `tty`.
fn stable_names(root: &Path, dir: &str, tty: &str) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(under(root, dir)) else {
        return Vec::new();
    };
    let mut out: Vec<String> = entries
        .flatten()
        .filter(|e| {
            std::fs::read_link(e.path())
                .ok()
                .and_then(|l| l.file_name().map(|n| n == tty))
                .unwrap_or(false)
        })
        .map(|e| format!("{}/{}", dir, e.file_name().to_string_lossy()))
        .collect();
    out.sort();
    out
}

const RULE_FIX: &str = "install the shipped udev rule: sudo cp packaging/udev/99-mti-shm.rules \
     /etc/udev/rules.d/ && sudo udevadm control --reload && sudo udevadm trigger, then replug \
     the device (the Debian package installs it)";

/// The checks of one port node (`/dev/…` as the user names it): it exists and the user may
/// open it.
fn node_checks(root: &Path, user: &User, dev: &str, out: &mut Vec<Finding>) -> bool {
    let path = under(root, dev);
    let meta = match std::fs::metadata(&path) {
        Ok(m) => m,
        Err(e) => {
            out.push(
                Finding::new(
                    Check::Node,
                    Status::Problem,
                    Some(dev),
                    format!("{dev}: {e}"),
                )
                .fix("check the cable and `dmesg | tail`; `mti-driver list-ports` lists the ports"),
            );
            return false;
        }
    };
    out.push(Finding::new(
        Check::Node,
        Status::Ok,
        Some(dev),
        format!("{dev} exists"),
    ));
    let (mode, owner, group) = (meta.mode() & 0o777, meta.uid(), meta.gid());
    if user.can_read_write(mode, owner, group) {
        out.push(Finding::new(
            Check::Permission,
            Status::Ok,
            Some(dev),
            format!("you (uid {}) may read and write {dev}", user.uid),
        ));
        return true;
    }
    let (gname, members) = group_of(root, group).unwrap_or((group.to_string(), Vec::new()));
    let me = user_name(root, user.uid);
    let listed = me.as_ref().is_some_and(|n| members.contains(n));
    let fix = if mode & 0o060 != 0o060 {
        format!("the node's group may not read and write it (mode {mode:o}); {RULE_FIX}")
    } else if listed {
        format!(
            "you are in group `{gname}` but this login session is not yet: log out and in \
             again (or run `newgrp {gname}`)"
        )
    } else {
        format!(
            "add yourself to group `{gname}`: sudo usermod -aG {gname} $USER, then log out and \
             in again"
        )
    };
    out.push(
        Finding::new(
            Check::Permission,
            Status::Problem,
            Some(dev),
            format!(
                "you (uid {}) may not open {dev}: mode {mode:o}, owner {owner}, group `{gname}`",
                user.uid
            ),
        )
        .fix(fix),
    );
    false
}

/// Every check of `root` that needs no device conversation: for `port` if given (a path as
/// the user names it), else for every Xsens USB port found. The second value lists the
/// ports that the user may open (candidates for [`probe`]).
pub fn examine(root: &Path, user: &User, port: Option<&str>) -> (Vec<Finding>, Vec<String>) {
    let mut out = Vec::new();
    let ports = usb_ports(root);
    let usb_devices = xsens_usb_devices(root);
    let rule = UDEV_RULE_PATHS.iter().any(|p| root.join(p).is_file());

    // Which ports to look at.
    let targets: Vec<(String, Option<UsbPort>)> = match port {
        Some(p) => {
            let tty = Path::new(p)
                .canonicalize()
                .ok()
                .and_then(|c| c.file_name().map(|n| n.to_string_lossy().into_owned()))
                .or_else(|| {
                    Path::new(p)
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                })
                .unwrap_or_default();
            vec![(p.to_owned(), ports.iter().find(|u| u.tty == tty).cloned())]
        }
        None => ports
            .iter()
            .filter(|u| u.is_xsens())
            .map(|u| (u.dev_path(), Some(u.clone())))
            .collect(),
    };

    // Plugged in at all, and does the kernel give it a port?
    if port.is_none() {
        if usb_devices.is_empty() {
            out.push(
                Finding::new(
                    Check::Device,
                    Status::Problem,
                    None,
                    "no Xsens USB device (vendor 0x2639) is plugged in".to_owned(),
                )
                .fix(
                    "plug the MTi in (USB, or its converter cable) and check `lsusb` lists \
                     2639:xxxx; for a device behind another RS-232/UART adapter, give --port PATH",
                ),
            );
        } else {
            out.push(Finding::new(
                Check::Device,
                Status::Ok,
                None,
                format!(
                    "Xsens USB device(s) plugged in: {}",
                    usb_devices
                        .iter()
                        .map(|(d, pid)| format!("{d} (2639:{pid:04x})"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
    }
    for (dev, pid) in &usb_devices {
        let module = module_for(*pid);
        let loaded = under(root, "/sys/module").join(module).is_dir();
        let has_port = ports.iter().any(|p| p.is_xsens() && p.pid == *pid);
        if !loaded {
            out.push(
                Finding::new(
                    Check::Module,
                    Status::Problem,
                    None,
                    format!(
                        "USB device {dev} (2639:{pid:04x}) needs the kernel module `{module}`, \
                         which is not loaded"
                    ),
                )
                .fix(format!(
                    "sudo modprobe {module}; to load it at every boot: echo {module} | sudo tee \
                     /etc/modules-load.d/{module}.conf"
                )),
            );
        } else if !has_port {
            out.push(
                Finding::new(
                    Check::Module,
                    Status::Problem,
                    None,
                    format!("`{module}` is loaded but USB device {dev} has no serial port"),
                )
                .fix("check `dmesg | tail` after replugging; a kernel older than 3.10 has no xsens_mt"),
            );
        } else {
            out.push(Finding::new(
                Check::Module,
                Status::Ok,
                None,
                format!("`{module}` is loaded and serves {dev}"),
            ));
        }
    }

    let mut openable = Vec::new();
    for (dev, usb) in &targets {
        if node_checks(root, user, dev, &mut out) {
            openable.push(dev.clone());
        }
        let Some(usb) = usb else { continue };
        if let Some(ms) = usb.latency_timer_ms {
            let sysfs = format!("/sys/bus/usb-serial/devices/{}/latency_timer", usb.tty);
            if ms > 1 {
                out.push(
                    Finding::new(
                        Check::LatencyTimer,
                        Status::Warn,
                        Some(dev),
                        format!(
                            "the converter's latency timer is {ms} ms: samples arrive in {ms} ms \
                             bursts (the driver's stamps correct for it, consumers still see \
                             the bursts)"
                        ),
                    )
                    .fix(format!(
                        "echo 1 | sudo tee {sysfs} (until replugged); the shipped udev rule sets \
                         it at every plug-in"
                    )),
                );
            } else {
                out.push(Finding::new(
                    Check::LatencyTimer,
                    Status::Ok,
                    Some(dev),
                    format!("the converter's latency timer is {ms} ms"),
                ));
            }
        }
        let mut names = stable_names(root, "/dev/serial/by-id", &usb.tty);
        names.extend(stable_names(root, "/dev/mti", &usb.tty));
        if names.is_empty() {
            out.push(
                Finding::new(
                    Check::StableName,
                    Status::Warn,
                    Some(dev),
                    format!("{dev} has no name that survives replugging"),
                )
                .fix(format!("{RULE_FIX}; it adds /dev/mti/<serial number>")),
            );
        } else {
            out.push(Finding::new(
                Check::StableName,
                Status::Ok,
                Some(dev),
                format!(
                    "stable name(s): {} (use one as driver.port)",
                    names.join(", ")
                ),
            ));
        }
    }

    if modem_manager_runs(root) {
        if rule {
            out.push(Finding::new(
                Check::ModemManager,
                Status::Ok,
                None,
                "ModemManager runs; the udev rule tells it to leave Xsens ports alone".to_owned(),
            ));
        } else {
            out.push(
                Finding::new(
                    Check::ModemManager,
                    Status::Warn,
                    None,
                    "ModemManager runs and probes every new serial port for about 20 s, which \
                     garbles the driver's handshake"
                        .to_owned(),
                )
                .fix(format!(
                    "{RULE_FIX} (it sets ID_MM_DEVICE_IGNORE); or, if this machine has no modem: \
                     sudo systemctl disable --now ModemManager"
                )),
            );
        }
    } else {
        out.push(Finding::new(
            Check::ModemManager,
            Status::Ok,
            None,
            "ModemManager does not run".to_owned(),
        ));
    }
    if rule {
        out.push(Finding::new(
            Check::UdevRule,
            Status::Ok,
            None,
            "the mti-shm udev rule is installed".to_owned(),
        ));
    } else {
        out.push(
            Finding::new(
                Check::UdevRule,
                Status::Warn,
                None,
                "the mti-shm udev rule is not installed".to_owned(),
            )
            .fix(RULE_FIX),
        );
    }
    (out, openable)
}

/// Asks the device on `port` who it is (probing the usual baud rates, or `baud` first) and
/// leaves it measuring again.
pub fn probe(port: &str, baud: Option<u32>) -> Finding {
    let first = baud.unwrap_or(super::port::PROBE_BAUDS[0]);
    let result = Connection::open(port, first).and_then(|mut c| c.identify(baud));
    match result {
        Ok(id) => Finding::new(
            Check::Answer,
            Status::Ok,
            Some(port),
            format!(
                "an Xsens {} answers: device id {}, {}, firmware {}, at {} Bd",
                id.device_id.device_type().name(),
                id.device_id,
                id.product_code,
                id.firmware,
                id.baud
            ),
        ),
        Err(e) => Finding::new(Check::Answer, Status::Problem, Some(port), e.to_string()).fix(
            "check that the device is powered and that no other program holds the port \
             (`fuser PORT`); give the baud rate with --baud if it is unusual",
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::{PermissionsExt, symlink};

    /// A fake root with one USB serial port `tty` of `vid:pid` bound to `driver`.
    struct Fake {
        dir: tempfile::TempDir,
    }

    impl Fake {
        fn new() -> Self {
            let dir = tempfile::tempdir().expect("tempdir");
            for d in [
                "sys/class/tty",
                "sys/bus/usb/devices",
                "sys/module",
                "dev",
                "proc",
                "etc",
            ] {
                std::fs::create_dir_all(dir.path().join(d)).expect("mkdir");
            }
            std::fs::write(
                dir.path().join("etc/group"),
                "root:x:0:\ndialout:x:20:bob\nalice:x:1000:\n",
            )
            .expect("group");
            std::fs::write(
                dir.path().join("etc/passwd"),
                "root:x:0:0::/root:/bin/sh\nalice:x:1000:1000::/home/alice:/bin/sh\nbob:x:1001:1001::/home/bob:/bin/sh\n",
            )
            .expect("passwd");
            Self { dir }
        }

        fn root(&self) -> &Path {
            self.dir.path()
        }

        fn mkdir(&self, p: &str) -> PathBuf {
            let p = self.root().join(p);
            std::fs::create_dir_all(&p).expect("mkdir");
            p
        }

        fn write(&self, p: &str, text: &str) {
            let p = self.root().join(p);
            if let Some(d) = p.parent() {
                std::fs::create_dir_all(d).expect("mkdir");
            }
            std::fs::write(p, text).expect("write");
        }

        /// Plugs in a USB device with one port, as sysfs lays it out.
        fn plug(&self, tty: &str, pid: u16, driver: &str, latency: Option<u32>) {
            let usb = self.mkdir("sys/devices/pci0/usb1/1-1");
            std::fs::write(usb.join("idVendor"), "2639\n").expect("vid");
            std::fs::write(usb.join("idProduct"), format!("{pid:04x}\n")).expect("pid");
            std::fs::write(usb.join("serial"), "03700715\n").expect("serial");
            let port = self.mkdir(&format!("sys/devices/pci0/usb1/1-1/1-1:1.0/{tty}"));
            let drv = self.mkdir(&format!("sys/bus/usb-serial/drivers/{driver}"));
            symlink(&drv, port.join("driver")).expect("driver link");
            if let Some(ms) = latency {
                std::fs::write(port.join("latency_timer"), format!("{ms}\n")).expect("latency");
            }
            let class = self.mkdir(&format!("sys/class/tty/{tty}"));
            symlink(&port, class.join("device")).expect("device link");
            symlink(&usb, self.root().join("sys/bus/usb/devices/1-1")).expect("usb link");
        }

        fn node(&self, tty: &str, mode: u32) {
            let p = self.root().join("dev").join(tty);
            std::fs::write(&p, "").expect("node");
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).expect("chmod");
        }

        fn module(&self, name: &str) {
            self.mkdir(&format!("sys/module/{name}"));
        }
    }

    fn find(f: &[Finding], check: Check) -> Vec<&Finding> {
        f.iter().filter(|x| x.check == check).collect()
    }

    fn worst(f: &[Finding], check: Check) -> Option<Status> {
        find(f, check).iter().map(|x| x.status).max()
    }

    /// A user who owns nothing and is in no group that matters.
    fn alice() -> User {
        User {
            uid: 1000,
            gids: vec![1000],
        }
    }

    #[test]
    fn no_device_is_a_problem_with_a_fix() {
        let fake = Fake::new();
        let (f, ports) = examine(fake.root(), &alice(), None);
        let d = find(&f, Check::Device);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].status, Status::Problem);
        assert!(d[0].fix.as_deref().unwrap_or("").contains("lsusb"));
        assert!(ports.is_empty());
    }

    #[test]
    fn a_node_the_user_may_not_open_names_the_group_to_join() {
        let fake = Fake::new();
        fake.plug("ttyUSB0", 0x0001, "xsens_mt", None);
        fake.module("xsens_mt");
        fake.node("ttyUSB0", 0o660);
        let (f, ports) = examine(fake.root(), &alice(), None);
        let p = find(&f, Check::Permission);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].status, Status::Problem);
        assert_eq!(p[0].port.as_deref(), Some("/dev/ttyUSB0"));
        let fix = p[0].fix.as_deref().unwrap_or("");
        // The fake node belongs to the test's own group (root's), whose name comes from etc/group.
        assert!(fix.contains("usermod -aG"), "{fix}");
        assert!(ports.is_empty());
        // The same node with o+rw: fine.
        fake.node("ttyUSB0", 0o666);
        let (f, ports) = examine(fake.root(), &alice(), None);
        assert_eq!(worst(&f, Check::Permission), Some(Status::Ok));
        assert_eq!(ports, vec!["/dev/ttyUSB0".to_owned()]);
    }

    #[test]
    fn a_user_listed_in_the_group_but_not_in_this_session_is_told_to_log_in_again() {
        let fake = Fake::new();
        fake.plug("ttyUSB0", 0x0001, "xsens_mt", None);
        fake.node("ttyUSB0", 0o660);
        // SAFETY: getegid has no preconditions.
        let my_gid = unsafe { libc::getegid() };
        fake.write("etc/group", &format!("dialout:x:{my_gid}:bob\n"));
        let bob = User {
            uid: 1001,
            gids: vec![1001],
        };
        let (f, _) = examine(fake.root(), &bob, None);
        let p = find(&f, Check::Permission);
        assert_eq!(p[0].status, Status::Problem);
        assert!(
            p[0].fix.as_deref().unwrap_or("").contains("log out and in"),
            "{:?}",
            p[0]
        );
        assert!(p[0].what.contains("`dialout`"), "{}", p[0].what);
        // In the group in this session: may open it.
        let bob_now = User {
            uid: 1001,
            gids: vec![1001, my_gid],
        };
        let (f, _) = examine(fake.root(), &bob_now, None);
        assert_eq!(worst(&f, Check::Permission), Some(Status::Ok));
    }

    #[test]
    fn modem_manager_without_the_rule_is_a_warning_and_the_rule_settles_it() {
        let fake = Fake::new();
        fake.write("proc/812/comm", "ModemManager\n");
        fake.write("proc/1/comm", "systemd\n");
        let (f, _) = examine(fake.root(), &alice(), None);
        let m = find(&f, Check::ModemManager);
        assert_eq!(m[0].status, Status::Warn);
        let fix = m[0].fix.as_deref().unwrap_or("");
        assert!(
            fix.contains("99-mti-shm.rules") && fix.contains("ModemManager"),
            "{fix}"
        );
        assert_eq!(worst(&f, Check::UdevRule), Some(Status::Warn));
        fake.write("etc/udev/rules.d/99-mti-shm.rules", "# installed\n");
        let (f, _) = examine(fake.root(), &alice(), None);
        assert_eq!(worst(&f, Check::ModemManager), Some(Status::Ok));
        assert_eq!(worst(&f, Check::UdevRule), Some(Status::Ok));
    }

    #[test]
    fn a_16_ms_latency_timer_is_a_warning_naming_the_sysfs_file() {
        let fake = Fake::new();
        fake.plug("ttyUSB1", 0xD00D, "ftdi_sio", Some(16));
        fake.module("ftdi_sio");
        fake.node("ttyUSB1", 0o666);
        let (f, _) = examine(fake.root(), &alice(), None);
        let l = find(&f, Check::LatencyTimer);
        assert_eq!(l.len(), 1);
        assert_eq!(l[0].status, Status::Warn);
        assert!(l[0].what.contains("16 ms"));
        let fix = l[0].fix.as_deref().unwrap_or("");
        assert!(
            fix.contains("echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB1/latency_timer"),
            "{fix}"
        );
        fake.write(
            "sys/devices/pci0/usb1/1-1/1-1:1.0/ttyUSB1/latency_timer",
            "1\n",
        );
        let (f, _) = examine(fake.root(), &alice(), None);
        assert_eq!(worst(&f, Check::LatencyTimer), Some(Status::Ok));
    }

    #[test]
    fn a_missing_module_is_a_problem_naming_modprobe() {
        let fake = Fake::new();
        // The USB device is there, but without the module the kernel made no port.
        let usb = fake.mkdir("sys/bus/usb/devices/1-2");
        std::fs::write(usb.join("idVendor"), "2639\n").expect("vid");
        std::fs::write(usb.join("idProduct"), "0001\n").expect("pid");
        let (f, _) = examine(fake.root(), &alice(), None);
        let m = find(&f, Check::Module);
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].status, Status::Problem);
        assert!(
            m[0].fix
                .as_deref()
                .unwrap_or("")
                .contains("sudo modprobe xsens_mt")
        );
        assert_eq!(worst(&f, Check::Device), Some(Status::Ok));
        fake.module("xsens_mt");
        let (f, _) = examine(fake.root(), &alice(), None);
        assert!(
            find(&f, Check::Module)[0].what.contains("no serial port"),
            "loaded but no port is its own problem"
        );
    }

    #[test]
    fn stable_names_are_found_through_by_id_links() {
        let fake = Fake::new();
        fake.plug("ttyUSB0", 0x0001, "xsens_mt", None);
        fake.module("xsens_mt");
        fake.node("ttyUSB0", 0o666);
        let (f, _) = examine(fake.root(), &alice(), None);
        assert_eq!(worst(&f, Check::StableName), Some(Status::Warn));
        fake.mkdir("dev/serial/by-id");
        symlink(
            "../../ttyUSB0",
            fake.root()
                .join("dev/serial/by-id/usb-Xsens_MTi-10_IMU_03700715-if00-port0"),
        )
        .expect("link");
        let (f, _) = examine(fake.root(), &alice(), None);
        let s = find(&f, Check::StableName);
        assert_eq!(s[0].status, Status::Ok);
        assert!(
            s[0].what
                .contains("/dev/serial/by-id/usb-Xsens_MTi-10_IMU_03700715")
        );
        assert_eq!(worst(&f, Check::Module), Some(Status::Ok));
    }

    #[test]
    fn root_may_open_anything_and_groups_count() {
        let root = User {
            uid: 0,
            gids: vec![0],
        };
        assert!(root.can_read_write(0o000, 5, 5));
        let u = User {
            uid: 7,
            gids: vec![20],
        };
        assert!(u.can_read_write(0o660, 0, 20));
        assert!(!u.can_read_write(0o640, 0, 20));
        assert!(u.can_read_write(0o600, 7, 0));
        assert!(!u.can_read_write(0o660, 0, 21));
        assert!(u.can_read_write(0o666, 0, 21));
    }
}
