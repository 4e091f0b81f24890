//! An attitude estimator fed by the `filtered` topic: a Madgwick AHRS (the `ahrs` crate) that
//! prints roll, pitch and yaw (degrees) ten times a second. This is the way the crate is meant
//! to be linked: subscribe, sleep on the event, read in place, use the sample's own time step.
//!
//! `cargo run --release --example ahrs -p mti-client -- [CONFIG.toml]` while `mti up` runs.

use ahrs::{Ahrs, Madgwick};
use mti_client::Client;
use mti_config::{ConfigFile, TransportConfig};
use nalgebra::Vector3;
use std::time::Duration;

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).map(std::path::PathBuf::from);
    let transport: TransportConfig = ConfigFile::load(path.as_deref())?.section("transport")?;
    let client = Client::new("imu0", &transport)?;
    let mut filtered = client.subscribe_filtered()?;
    let mut filter: Option<Madgwick<f64>> = None;
    let mut last_stamp = 0u64;
    let mut n = 0u64;
    loop {
        let Some(s) = filtered.recv_timeout(Duration::from_secs(2))? else {
            eprintln!("no samples (is `mti up` running?)");
            continue;
        };
        if s.new_session || last_stamp == 0 {
            filter = None;
        }
        let dt = (s.stamp_ns.saturating_sub(last_stamp)) as f64 * 1e-9;
        last_stamp = s.stamp_ns;
        let f = filter.get_or_insert_with(|| {
            Madgwick::new(if dt > 0.0 && dt < 1.0 { dt } else { 0.01 }, 0.05)
        });
        let gyr = Vector3::new(s.gyr[0], s.gyr[1], s.gyr[2]);
        let acc = Vector3::new(s.acc[0], s.acc[1], s.acc[2]);
        let Ok(q) = f.update_imu(&gyr, &acc) else {
            continue;
        };
        n += 1;
        if n.is_multiple_of(10) {
            let (roll, pitch, yaw) = q.euler_angles();
            println!(
                "seq {:7}  roll {:+7.2}°  pitch {:+7.2}°  yaw {:+7.2}°",
                s.seq,
                roll.to_degrees(),
                pitch.to_degrees(),
                yaw.to_degrees()
            );
        }
    }
}
