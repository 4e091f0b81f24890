//! `diagnose` on fake sysfs/dev/proc/etc trees: each problem is named, with its fix.

use mti_doctor::{Problem, UDEV_RULE, diagnose};
use std::os::unix::fs::{PermissionsExt, symlink};
use std::path::Path;

/// What a fake machine looks like.
struct Machine {
    /// USB vendor, product of the attached device; None: nothing attached.
    usb: Option<(&'static str, &'static str)>,
    /// Whether a kernel driver made a serial port of it.
    port: bool,
    /// The FTDI latency timer, if the port has one.
    latency_ms: Option<u32>,
    /// The user's groups (besides their own 1000).
    user_in_dialout: bool,
    /// ModemManager runs.
    modemmanager: bool,
    /// The udev rule is installed.
    rule: bool,
}

const HEALTHY: Machine = Machine {
    usb: Some(("0403", "d38b")),
    port: true,
    latency_ms: Some(1),
    user_in_dialout: true,
    modemmanager: false,
    rule: false,
};

fn write(p: &Path, text: &str) {
    std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
    std::fs::write(p, text).expect("write");
}

fn build(m: &Machine) -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("tempdir");
    let r = dir.path();
    std::fs::create_dir_all(r.join("sys/class/tty")).expect("mkdir");
    std::fs::create_dir_all(r.join("sys/bus/usb/devices")).expect("mkdir");
    write(
        &r.join("etc/group"),
        "root:x:0:\ndialout:x:20:\nuser:x:1000:\n",
    );
    let groups = if m.user_in_dialout { "1000 20" } else { "1000" };
    write(
        &r.join("proc/self/status"),
        &format!(
            "Name:\tmti\nUid:\t1000\t1000\t1000\t1000\nGid:\t1000\t1000\t1000\t1000\nGroups:\t{groups}\n"
        ),
    );
    write(&r.join("proc/1/comm"), "systemd\n");
    if m.modemmanager {
        write(&r.join("proc/4242/comm"), "ModemManager\n");
    }
    if m.rule {
        write(&r.join("etc/udev/rules.d").join(UDEV_RULE), "# installed\n");
    }
    if let Some((vendor, product)) = m.usb {
        let usb = r.join("sys/devices/pci0000:00/0000:00:14.0/usb1/1-1");
        write(&usb.join("idVendor"), &format!("{vendor}\n"));
        write(&usb.join("idProduct"), &format!("{product}\n"));
        write(&usb.join("serial"), "XSUO1234\n");
        symlink(&usb, r.join("sys/bus/usb/devices/1-1")).expect("symlink");
        if m.port {
            let port = usb.join("1-1:1.0/ttyUSB0");
            std::fs::create_dir_all(&port).expect("mkdir");
            let driver = r.join("sys/bus/usb-serial/drivers/ftdi_sio");
            std::fs::create_dir_all(&driver).expect("mkdir");
            symlink(&driver, port.join("driver")).expect("symlink");
            if let Some(ms) = m.latency_ms {
                write(&port.join("latency_timer"), &format!("{ms}\n"));
            }
            std::fs::create_dir_all(r.join("sys/class/tty/ttyUSB0")).expect("mkdir");
            symlink(&port, r.join("sys/class/tty/ttyUSB0/device")).expect("symlink");
            let node = r.join("dev/ttyUSB0");
            write(&node, "");
            std::os::unix::fs::chown(&node, Some(0), Some(20)).expect("chown (tests run as root)");
            std::fs::set_permissions(&node, std::fs::Permissions::from_mode(0o660)).expect("chmod");
        }
    }
    // a port that is not an Xsens device, to be ignored
    let other = r.join("sys/devices/platform/serial8250/tty/ttyS0");
    std::fs::create_dir_all(&other).expect("mkdir");
    std::fs::create_dir_all(r.join("sys/class/tty/ttyS0")).expect("mkdir");
    symlink(&other, r.join("sys/class/tty/ttyS0/device")).expect("symlink");
    dir
}

fn problems(root: &Path) -> Vec<(Problem, String, String)> {
    diagnose(root, None)
        .into_iter()
        .filter_map(|f| f.problem.map(|p| (p, f.message, f.fix)))
        .collect()
}

#[test]
fn a_healthy_machine_has_no_problem() {
    let t = build(&HEALTHY);
    let findings = diagnose(t.path(), None);
    assert!(
        findings.iter().all(|f| f.problem.is_none()),
        "{findings:#?}"
    );
    let port = findings
        .iter()
        .find(|f| f.check == "port")
        .expect("a port finding");
    assert!(port.message.contains("/dev/ttyUSB0"), "{}", port.message);
    assert!(port.message.contains("0403:d38b") && port.message.contains("XSUO1234"));
}

#[test]
fn no_device_is_named_with_its_fix() {
    let t = build(&Machine {
        usb: None,
        ..HEALTHY
    });
    let p = problems(t.path());
    assert_eq!(p.len(), 1, "{p:#?}");
    assert_eq!(p[0].0, Problem::NoDevice);
    assert!(p[0].2.contains("lsusb"), "{}", p[0].2);
}

#[test]
fn a_missing_kernel_module_is_named_with_its_fix() {
    let t = build(&Machine {
        usb: Some(("2639", "0017")),
        port: false,
        ..HEALTHY
    });
    let p = problems(t.path());
    assert_eq!(p.len(), 1, "{p:#?}");
    assert_eq!(
        p[0].0,
        Problem::ModuleMissing {
            usb_device: "1-1".to_owned()
        }
    );
    assert!(p[0].1.contains("xsens_mt"), "{}", p[0].1);
    assert!(p[0].2.contains("modprobe xsens_mt"), "{}", p[0].2);
}

#[test]
fn no_permission_is_named_with_its_fix() {
    let t = build(&Machine {
        user_in_dialout: false,
        ..HEALTHY
    });
    let p = problems(t.path());
    assert_eq!(p.len(), 1, "{p:#?}");
    assert_eq!(
        p[0].0,
        Problem::NoPermission {
            node: "/dev/ttyUSB0".into(),
            group: "dialout".to_owned(),
            mode: 0o660
        }
    );
    assert!(p[0].2.contains("usermod -aG dialout"), "{}", p[0].2);
}

#[test]
fn modemmanager_is_named_unless_the_udev_rule_is_installed() {
    let t = build(&Machine {
        modemmanager: true,
        ..HEALTHY
    });
    let p = problems(t.path());
    assert_eq!(p.len(), 1, "{p:#?}");
    assert_eq!(p[0].0, Problem::ModemManager { pid: 4242 });
    assert!(
        p[0].2.contains("ID_MM_DEVICE_IGNORE")
            && p[0].2.contains("systemctl disable --now ModemManager")
    );
    let t = build(&Machine {
        modemmanager: true,
        rule: true,
        ..HEALTHY
    });
    assert!(problems(t.path()).is_empty());
}

#[test]
fn a_16_ms_latency_timer_is_named_with_its_fix() {
    let t = build(&Machine {
        latency_ms: Some(16),
        ..HEALTHY
    });
    let p = problems(t.path());
    assert_eq!(p.len(), 1, "{p:#?}");
    assert!(matches!(&p[0].0, Problem::LatencyTimer { port, ms: 16, .. } if port == "ttyUSB0"));
    assert!(
        p[0].2
            .contains("echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer"),
        "{}",
        p[0].2
    );
}

#[test]
fn every_problem_at_once_is_named() {
    let t = build(&Machine {
        latency_ms: Some(16),
        user_in_dialout: false,
        modemmanager: true,
        ..HEALTHY
    });
    let kinds: Vec<&'static str> = diagnose(t.path(), None)
        .into_iter()
        .filter(|f| f.problem.is_some())
        .map(|f| f.check)
        .collect();
    assert_eq!(kinds, ["permission", "latency", "modemmanager"]);
    // a port filter that names another port finds no device
    let p: Vec<_> = diagnose(t.path(), Some("/dev/ttyUSB7"))
        .into_iter()
        .filter_map(|f| f.problem)
        .collect();
    assert!(p.contains(&Problem::NoDevice), "{p:?}");
}
