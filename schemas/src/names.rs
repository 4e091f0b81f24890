//! Service names (`mti/<device>/raw`, `mti/<device>/filtered`) and MCAP topic names.

use thiserror::Error;

/// The device name used when none is given.
pub const DEFAULT_DEVICE: &str = "imu0";

/// A device name that is not usable in a service name.
#[derive(Debug, Error, PartialEq, Eq)]
#[error("invalid device name `{0}`: use 1 to 64 characters from A-Z a-z 0-9 _ -")]
pub struct InvalidDeviceName(pub String);

/// Checks a device name: 1–64 characters of `[A-Za-z0-9_-]`.
pub fn validate_device(device: &str) -> Result<(), InvalidDeviceName> {
    let ok = !device.is_empty()
        && device.len() <= 64
        && device
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(InvalidDeviceName(device.to_owned()))
    }
}

/// The two topics a device publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// Calibrated samples as the driver read them.
    Raw,
    /// Samples denoised by the filter service.
    Filtered,
}

impl Topic {
    /// `"raw"` or `"filtered"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Topic::Raw => "raw",
            Topic::Filtered => "filtered",
        }
    }
}

impl std::str::FromStr for Topic {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "raw" => Ok(Topic::Raw),
            "filtered" => Ok(Topic::Filtered),
            other => Err(format!("unknown topic `{other}`: expected raw or filtered")),
        }
    }
}

/// The iceoryx2 service name of a device's topic: `mti/<device>/<topic>`. The event service
/// that signals new samples has the same name.
pub fn service_name(device: &str, topic: Topic) -> String {
    format!("mti/{device}/{}", topic.as_str())
}

/// The iceoryx2 service name of a device's information (id, product code, firmware …;
/// [`crate::device_info::DeviceInfo`]): `mti/<device>/device`.
pub fn device_info_service_name(device: &str) -> String {
    format!("mti/{device}/device")
}

/// The iceoryx2 service name of a driver's counters ([`crate::stats::DriverStats`]):
/// `mti/<device>/stats`.
pub fn stats_service_name(device: &str) -> String {
    format!("mti/{device}/stats")
}

/// The iceoryx2 service name of a filter service's counters
/// ([`crate::stats::FilterStats`]): `mti/<device>/filter_stats`.
pub fn filter_stats_service_name(device: &str) -> String {
    format!("mti/{device}/filter_stats")
}

/// The MCAP topic of a device's channel: `/mti/<device>/<channel>` (`raw`, `filtered`, `imu`,
/// `truth`).
pub fn mcap_topic(device: &str, channel: &str) -> String {
    format!("/mti/{device}/{channel}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_design() {
        assert_eq!(service_name("imu0", Topic::Raw), "mti/imu0/raw");
        assert_eq!(
            service_name("left-wing", Topic::Filtered),
            "mti/left-wing/filtered"
        );
        assert_eq!(mcap_topic("imu0", "imu"), "/mti/imu0/imu");
        assert_eq!(stats_service_name("imu0"), "mti/imu0/stats");
        assert_eq!(filter_stats_service_name("imu0"), "mti/imu0/filter_stats");
    }

    #[test]
    fn device_names_are_checked() {
        assert!(validate_device("imu0").is_ok());
        assert!(validate_device("a_b-C9").is_ok());
        for bad in ["", "a/b", "imu 0", "ü", &"x".repeat(65)] {
            assert_eq!(validate_device(bad), Err(InvalidDeviceName(bad.to_owned())));
        }
    }
}
