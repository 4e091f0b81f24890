//! `mti doctor`: what stands between a plugged-in Xsens MTi and a working driver, and the fix
//! for each. Every check reads files under a root folder (`/` on a real machine, a fake tree in
//! tests): the serial ports in `sys/class/tty`, their USB ids, driver and FTDI latency timer,
//! the device nodes in `dev` and their permissions for the user of `proc/self/status` and the
//! groups of `etc/group`, the kernel modules in `sys/module`, ModemManager among the processes
//! of `proc`, and the udev rule in `etc/udev/rules.d` or `usr/lib/udev/rules.d`.

use std::fmt;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// USB vendor id of Xsens.
pub const XSENS_VENDOR: u16 = 0x2639;
/// USB vendor id of FTDI, whose chips are in the Xsens USB-serial converter cables.
pub const FTDI_VENDOR: u16 = 0x0403;
/// FTDI product ids of the Xsens converters (0xd388-0xd38f).
pub const XSENS_FTDI_PRODUCTS: std::ops::RangeInclusive<u16> = 0xd388..=0xd38f;
/// The name of the shipped udev rule file.
pub const UDEV_RULE: &str = "60-mti-shm.rules";

/// What a check found wrong (or that nothing is there to check).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Problem {
    /// No serial port of an Xsens device (or converter) exists.
    NoDevice,
    /// An Xsens USB device is attached but no kernel driver made a serial port of it.
    ModuleMissing {
        /// The USB device's sysfs name (`1-1`).
        usb_device: String,
    },
    /// The device node is missing although sysfs lists the port.
    NodeMissing {
        /// The node, `/dev/ttyUSB0`.
        node: PathBuf,
    },
    /// The user may not read and write the device node.
    NoPermission {
        /// The node.
        node: PathBuf,
        /// Its group's name (or number).
        group: String,
        /// Its mode bits.
        mode: u32,
    },
    /// ModemManager runs and no udev rule tells it to leave the ports alone.
    ModemManager {
        /// Its pid.
        pid: u32,
    },
    /// The device on a port does not answer (`mti doctor --probe`).
    NoAnswer {
        /// The port.
        port: String,
        /// What the attempt ended with.
        error: String,
    },
    /// The FTDI converter's latency timer is above 1 ms: samples arrive in bursts.
    LatencyTimer {
        /// The port, `ttyUSB0`.
        port: String,
        /// The timer, ms.
        ms: u32,
        /// The sysfs file that holds it.
        file: PathBuf,
    },
}

/// One check's outcome.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Finding {
    /// What was checked (`port`, `permission`, `modemmanager`, `module`, `latency`, `udev`).
    pub check: &'static str,
    /// The problem, or `None` when the check passed.
    pub problem: Option<Problem>,
    /// What was found, in words.
    pub message: String,
    /// How to fix it (empty when the check passed).
    pub fix: String,
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mark = if self.problem.is_some() { "✗" } else { "✓" };
        write!(f, "{mark} {}: {}", self.check, self.message)?;
        if !self.fix.is_empty() {
            write!(f, "\n    fix: {}", self.fix)?;
        }
        Ok(())
    }
}

/// A serial port of an Xsens device found in sysfs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct XsensPort {
    /// `ttyUSB0`, `ttyACM0`.
    pub name: String,
    /// USB vendor and product id.
    pub vendor: u16,
    /// USB product id.
    pub product: u16,
    /// The USB serial number, if the device has one.
    pub serial: Option<String>,
    /// The kernel driver of the port (`ftdi_sio`, `xsens_mt`, `cdc_acm`), if bound.
    pub driver: Option<String>,
    /// The port's sysfs device folder.
    pub sysfs: PathBuf,
}

/// Who runs the check: the uid and groups of `proc/self/status`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// Real user id.
    pub uid: u32,
    /// Supplementary groups and the primary group.
    pub gids: Vec<u32>,
}

fn read_trim(p: &Path) -> Option<String> {
    std::fs::read_to_string(p).ok().map(|s| s.trim().to_owned())
}

fn hex_id(p: &Path) -> Option<u16> {
    u16::from_str_radix(&read_trim(p)?, 16).ok()
}

/// Whether a USB vendor/product pair is an Xsens device or an Xsens converter.
pub fn is_xsens(vendor: u16, product: u16) -> bool {
    vendor == XSENS_VENDOR || (vendor == FTDI_VENDOR && XSENS_FTDI_PRODUCTS.contains(&product))
}

/// The USB device folder above a port's sysfs device folder (the first with `idVendor`).
fn usb_device_of(dev: &Path) -> Option<PathBuf> {
    let mut p = dev.canonicalize().ok()?;
    for _ in 0..5 {
        if p.join("idVendor").is_file() {
            return Some(p);
        }
        p = p.parent()?.to_path_buf();
    }
    None
}

/// The Xsens serial ports under `root/sys/class/tty`.
pub fn xsens_ports(root: &Path) -> Vec<XsensPort> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(root.join("sys/class/tty")) else {
        return out;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let dev = e.path().join("device");
        let Some(usb) = usb_device_of(&dev) else {
            continue;
        };
        let (Some(vendor), Some(product)) = (
            hex_id(&usb.join("idVendor")),
            hex_id(&usb.join("idProduct")),
        ) else {
            continue;
        };
        if !is_xsens(vendor, product) {
            continue;
        }
        let driver = std::fs::read_link(dev.join("driver"))
            .ok()
            .and_then(|l| l.file_name().map(|n| n.to_string_lossy().into_owned()));
        out.push(XsensPort {
            name,
            vendor,
            product,
            serial: read_trim(&usb.join("serial")),
            driver,
            sysfs: dev.canonicalize().unwrap_or(dev),
        });
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

/// USB devices of Xsens under `root/sys/bus/usb/devices` (by sysfs name).
fn xsens_usb_devices(root: &Path) -> Vec<(String, PathBuf)> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(root.join("sys/bus/usb/devices")) {
        for e in entries.flatten() {
            let p = e.path();
            if let (Some(v), Some(pr)) = (hex_id(&p.join("idVendor")), hex_id(&p.join("idProduct")))
                && is_xsens(v, pr)
            {
                out.push((e.file_name().to_string_lossy().into_owned(), p));
            }
        }
    }
    out.sort();
    out
}

/// The identity in `root/proc/self/status`.
pub fn identity(root: &Path) -> Option<Identity> {
    let text = std::fs::read_to_string(root.join("proc/self/status")).ok()?;
    let field = |key: &str| -> Vec<u32> {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .map(|v| {
                v.split_whitespace()
                    .filter_map(|x| x.parse().ok())
                    .collect()
            })
            .unwrap_or_default()
    };
    let uid = *field("Uid:").first()?;
    let mut gids = field("Groups:");
    gids.extend(field("Gid:").first());
    Some(Identity { uid, gids })
}

/// The name of group `gid` in `root/etc/group`, else the number.
fn group_name(root: &Path, gid: u32) -> String {
    std::fs::read_to_string(root.join("etc/group"))
        .ok()
        .and_then(|t| {
            t.lines().find_map(|l| {
                let mut f = l.split(':');
                let name = f.next()?;
                let _ = f.next();
                (f.next()?.parse::<u32>().ok()? == gid).then(|| name.to_owned())
            })
        })
        .unwrap_or_else(|| gid.to_string())
}

/// Whether `who` may read and write a file of `uid`/`gid`/`mode`.
pub fn may_read_write(who: &Identity, uid: u32, gid: u32, mode: u32) -> bool {
    if who.uid == 0 {
        return true;
    }
    let bits = if who.uid == uid {
        mode >> 6
    } else if who.gids.contains(&gid) {
        mode >> 3
    } else {
        mode
    };
    bits & 0o6 == 0o6
}

/// The pid of a running ModemManager under `root/proc`.
fn modemmanager_pid(root: &Path) -> Option<u32> {
    std::fs::read_dir(root.join("proc"))
        .ok()?
        .flatten()
        .find_map(|e| {
            let pid: u32 = e.file_name().to_string_lossy().parse().ok()?;
            (read_trim(&e.path().join("comm"))? == "ModemManager").then_some(pid)
        })
}

/// Whether the shipped udev rule is installed under `root`.
pub fn udev_rule_installed(root: &Path) -> bool {
    [
        "etc/udev/rules.d",
        "usr/lib/udev/rules.d",
        "lib/udev/rules.d",
    ]
    .iter()
    .any(|d| root.join(d).join(UDEV_RULE).is_file())
}

fn ok(check: &'static str, message: String) -> Finding {
    Finding {
        check,
        problem: None,
        message,
        fix: String::new(),
    }
}

fn bad(check: &'static str, problem: Problem, message: String, fix: String) -> Finding {
    Finding {
        check,
        problem: Some(problem),
        message,
        fix,
    }
}

/// Runs every check under `root`; `port` limits the port checks to one port name or path.
pub fn diagnose(root: &Path, port: Option<&str>) -> Vec<Finding> {
    let mut out = Vec::new();
    let rule = udev_rule_installed(root);
    let mut ports = xsens_ports(root);
    let any_port = !ports.is_empty();
    if let Some(p) = port {
        let want = Path::new(p)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned());
        ports.retain(|x| Some(&x.name) == want.as_ref());
    }

    // ports and kernel modules
    if ports.is_empty() {
        let attached = if any_port {
            Vec::new()
        } else {
            xsens_usb_devices(root)
        };
        if let Some((name, _)) = attached.first() {
            let module_loaded = root.join("sys/module/xsens_mt").is_dir();
            out.push(bad(
                "module",
                Problem::ModuleMissing {
                    usb_device: name.clone(),
                },
                format!(
                    "an Xsens USB device ({name}) is attached but has no serial port{}",
                    if module_loaded {
                        ""
                    } else {
                        "; the xsens_mt kernel module is not loaded"
                    }
                ),
                "load the kernel module: `sudo modprobe xsens_mt` (kernel 4.9+; for an \
                 FTDI-based converter `sudo modprobe ftdi_sio`), then replug the device"
                    .to_owned(),
            ));
        } else {
            out.push(bad(
                "port",
                Problem::NoDevice,
                match port {
                    Some(p) => format!("{p} is not the serial port of an Xsens device"),
                    None => "no Xsens device (USB vendor 0x2639, or an Xsens FTDI converter \
                             0403:d388-d38f) has a serial port"
                        .to_owned(),
                },
                "plug the MTi in (directly over USB or through its USB converter) and check \
                 that `lsusb` lists 2639 or 0403:d38x; `mti-driver list-ports` shows the ports"
                    .to_owned(),
            ));
        }
    }
    let who = identity(root);
    for p in &ports {
        let serial = p.serial.as_deref().unwrap_or("no serial number");
        out.push(ok(
            "port",
            format!(
                "/dev/{} is an Xsens device {:04x}:{:04x} ({serial}), driver {}",
                p.name,
                p.vendor,
                p.product,
                p.driver.as_deref().unwrap_or("none")
            ),
        ));
        let node = root.join("dev").join(&p.name);
        let shown = Path::new("/dev").join(&p.name);
        match std::fs::metadata(&node) {
            Err(_) => out.push(bad(
                "permission",
                Problem::NodeMissing {
                    node: shown.clone(),
                },
                format!(
                    "{} does not exist although the kernel lists the port",
                    shown.display()
                ),
                "check that udev runs (`systemctl status systemd-udevd`) and replug the device"
                    .to_owned(),
            )),
            Ok(meta) => {
                let mode = meta.mode() & 0o777;
                let group = group_name(root, meta.gid());
                let allowed = who
                    .as_ref()
                    .is_some_and(|w| may_read_write(w, meta.uid(), meta.gid(), mode));
                if allowed {
                    out.push(ok(
                        "permission",
                        format!(
                            "{} is readable and writable (group {group}, mode {mode:03o})",
                            shown.display()
                        ),
                    ));
                } else {
                    out.push(bad(
                        "permission",
                        Problem::NoPermission {
                            node: shown.clone(),
                            group: group.clone(),
                            mode,
                        },
                        format!(
                            "you may not read and write {} (group {group}, mode {mode:03o})",
                            shown.display()
                        ),
                        format!(
                            "add yourself to its group: `sudo usermod -aG {group} $USER`, then log \
                             out and in again (or install the udev rule {UDEV_RULE}, which gives \
                             the group dialout read and write)"
                        ),
                    ));
                }
            }
        }
        // the FTDI latency timer
        let timer = p.sysfs.join("latency_timer");
        if let Some(ms) = read_trim(&timer).and_then(|t| t.parse::<u32>().ok()) {
            let file = Path::new("/sys/bus/usb-serial/devices")
                .join(&p.name)
                .join("latency_timer");
            if ms > 1 {
                out.push(bad(
                    "latency",
                    Problem::LatencyTimer {
                        port: p.name.clone(),
                        ms,
                        file: file.clone(),
                    },
                    format!(
                        "the converter's USB latency timer on {} is {ms} ms: samples arrive in \
                         {ms} ms bursts",
                        p.name
                    ),
                    format!(
                        "set it to 1 ms: `echo 1 | sudo tee {}` (until the next plug-in), or \
                         install the udev rule {UDEV_RULE}, which does it at every plug-in",
                        file.display()
                    ),
                ));
            } else {
                out.push(ok(
                    "latency",
                    format!("the converter's latency timer on {} is {ms} ms", p.name),
                ));
            }
        }
    }
    // ModemManager
    match modemmanager_pid(root) {
        Some(pid) if !rule => out.push(bad(
            "modemmanager",
            Problem::ModemManager { pid },
            format!(
                "ModemManager runs (pid {pid}) and probes every new serial port for about 20 s, \
                 which blocks or garbles the MTi's port"
            ),
            format!(
                "install the udev rule {UDEV_RULE} (it sets ID_MM_DEVICE_IGNORE on Xsens ports): \
                 `sudo cp packaging/udev/{UDEV_RULE} /etc/udev/rules.d/ && sudo udevadm control \
                 --reload`, or stop it: `sudo systemctl disable --now ModemManager`"
            ),
        )),
        Some(pid) => out.push(ok(
            "modemmanager",
            format!(
                "ModemManager runs (pid {pid}) but the udev rule tells it to ignore Xsens ports"
            ),
        )),
        None => out.push(ok("modemmanager", "ModemManager does not run".to_owned())),
    }
    out.push(ok(
        "udev",
        if rule {
            format!("the udev rule {UDEV_RULE} is installed")
        } else {
            format!("the udev rule {UDEV_RULE} is not installed (optional; it fixes permissions, ModemManager and the latency timer at every plug-in)")
        },
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permissions_follow_owner_group_other() {
        let user = Identity {
            uid: 1000,
            gids: vec![1000, 20],
        };
        assert!(may_read_write(&user, 0, 20, 0o660));
        assert!(!may_read_write(&user, 0, 21, 0o660));
        assert!(may_read_write(&user, 1000, 21, 0o600));
        assert!(!may_read_write(&user, 0, 20, 0o640));
        assert!(may_read_write(&user, 0, 0, 0o666));
        assert!(may_read_write(
            &Identity {
                uid: 0,
                gids: vec![]
            },
            5,
            5,
            0
        ));
    }

    #[test]
    fn xsens_ids() {
        assert!(is_xsens(0x2639, 0x0017));
        assert!(is_xsens(0x0403, 0xd38b));
        assert!(!is_xsens(0x0403, 0x6001));
    }
}
