//! The smallest consumer: prints every filtered sample of `imu0` and what was missed.
//!
//! `cargo run --example consumer -p mti-client -- [CONFIG.toml]` while `mti up` runs.

use mti_client::Client;
use mti_config::{ConfigFile, TransportConfig};

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).map(std::path::PathBuf::from);
    let transport: TransportConfig = ConfigFile::load(path.as_deref())?.section("transport")?;
    let client = Client::new("imu0", &transport)?;
    let mut filtered = client.subscribe_filtered()?;
    for _ in 0..1000 {
        let s = filtered.recv()?;
        if s.missed_before > 0 {
            println!("({} samples missed)", s.missed_before);
        }
        println!(
            "seq {:6}  gyr {:+.5?} rad/s  acc {:+.4?} m/s²",
            s.seq, s.gyr, s.acc
        );
    }
    println!("{:?}", filtered.stats());
    Ok(())
}
