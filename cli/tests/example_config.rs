//! The example `mti.toml` at the repository root lists the defaults: it must parse strictly
//! and every section must equal the built-in defaults.

use mti_config::{ClientConfig, ConfigFile, TransportConfig};
use mti_driver::config::DriverConfig;
use mti_filter::config::FilterConfig;
use std::path::Path;

#[test]
fn example_config_is_the_defaults() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../mti.toml");
    let file = ConfigFile::load(Some(&path)).expect("mti.toml parses");
    let driver: DriverConfig = file.section("driver").expect("[driver]");
    let filter: FilterConfig = file.section("filter").expect("[filter]");
    let client: ClientConfig = file.section("client").expect("[client]");
    let transport: TransportConfig = file.section("transport").expect("[transport]");
    assert_eq!(driver, DriverConfig::default());
    assert_eq!(filter, FilterConfig::default());
    assert_eq!(client, ClientConfig::default());
    assert_eq!(transport, TransportConfig::default());
}
