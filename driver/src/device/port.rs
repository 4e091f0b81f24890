//! Serial ports: enumeration (Xsens devices marked), `auto` selection, opening at a baud rate.

use super::DeviceError;
use serialport::{SerialPort, SerialPortType};
use std::time::Duration;

/// USB vendor id of Xsens.
pub const XSENS_VID: u16 = 0x2639;

/// Baud rates probed when none is given, most likely first (Bd).
pub const PROBE_BAUDS: [u32; 6] = [115_200, 921_600, 460_800, 230_400, 2_000_000, 57_600];

/// Read timeout of an open port: how long one read waits for bytes.
pub const READ_TIMEOUT: Duration = Duration::from_millis(20);

/// One serial port as the system lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortEntry {
    /// Device path, e.g. `/dev/ttyUSB0`.
    pub path: String,
    /// USB vendor and product id, for USB ports.
    pub usb: Option<(u16, u16)>,
    /// Manufacturer and product strings, when known.
    pub description: String,
}

impl PortEntry {
    /// Whether this is an Xsens USB device.
    pub fn is_xsens(&self) -> bool {
        self.usb.is_some_and(|(vid, _)| vid == XSENS_VID)
    }

    /// The Xsens product name of a known USB product id (`docs/xbus.md`).
    pub fn xsens_product(&self) -> Option<&'static str> {
        let (vid, pid) = self.usb?;
        if vid != XSENS_VID {
            return None;
        }
        Some(match pid {
            0x0001 => "MTi-10 IMU",
            0x0002 => "MTi-20 VRU",
            0x0003 => "MTi-30 AHRS",
            0x0011 => "MTi-100",
            0x0012 => "MTi-200",
            0x0013 => "MTi-300",
            0x0017 => "MTi-G-700",
            _ => "Xsens device",
        })
    }
}

/// The serial ports of this machine.
pub fn list() -> Result<Vec<PortEntry>, DeviceError> {
    let ports = serialport::available_ports().map_err(DeviceError::List)?;
    Ok(ports
        .into_iter()
        .map(|p| {
            let (usb, description) = match &p.port_type {
                SerialPortType::UsbPort(u) => (
                    Some((u.vid, u.pid)),
                    [u.manufacturer.as_deref(), u.product.as_deref()]
                        .into_iter()
                        .flatten()
                        .collect::<Vec<_>>()
                        .join(" "),
                ),
                SerialPortType::PciPort => (None, "PCI".to_owned()),
                SerialPortType::BluetoothPort => (None, "Bluetooth".to_owned()),
                SerialPortType::Unknown => (None, String::new()),
            };
            PortEntry {
                path: p.port_name,
                usb,
                description,
            }
        })
        .collect())
}

/// The ports a spec names, in the order to try them: `auto` gives the Xsens USB ports (an
/// error if there is none), a comma-separated list its paths, anything else the one path.
pub fn candidates(spec: &str) -> Result<Vec<String>, DeviceError> {
    if spec != "auto" {
        return Ok(spec
            .split(',')
            .map(str::trim)
            .filter(|p| !p.is_empty())
            .map(str::to_owned)
            .collect());
    }
    let xsens: Vec<String> = list()?
        .into_iter()
        .filter(PortEntry::is_xsens)
        .map(|p| p.path)
        .collect();
    if xsens.is_empty() {
        return Err(DeviceError::NoXsensPort);
    }
    Ok(xsens)
}

/// Opens `path` at `baud` (8N1, no flow control) with [`READ_TIMEOUT`], input discarded.
pub fn open(path: &str, baud: u32) -> Result<Box<dyn SerialPort>, DeviceError> {
    let err = |source| DeviceError::Serial {
        port: path.to_owned(),
        source,
    };
    let port = serialport::new(path, baud)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(READ_TIMEOUT)
        .open()
        .map_err(err)?;
    port.clear(serialport::ClearBuffer::Input).map_err(err)?;
    Ok(port)
}
