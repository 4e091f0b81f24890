//! Times reading a recording: `cargo run --release -p mti-recording --example read_recording FILE.mcap`.
//! Prints the seconds `read_raw` and `read` took and the samples they returned.

use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args_os()
        .nth(1)
        .ok_or("usage: read_recording FILE.mcap")?;
    let path = std::path::Path::new(&path);
    let t = Instant::now();
    let raw = mti_recording::read_raw(path, None)?;
    println!(
        "read_raw: {} raw in {:.3} s",
        raw.len(),
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let all = mti_recording::read(path, None)?;
    println!(
        "read: {} raw, {} filtered, {} truth in {:.3} s",
        all.raw.len(),
        all.filtered.len(),
        all.truth.len(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
