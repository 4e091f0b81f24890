//! An event loop on the listener's file descriptor: one `epoll` instance waits on the `raw` and
//! `filtered` subscriptions of `imu0` (and could wait on sockets, timers … beside them); on a
//! wake-up, read the notifications with `publisher_state()`, then drain.
//!
//! `cargo run --example epoll -p mti-client -- [CONFIG.toml]` while `mti up` runs. With tokio,
//! wrap the descriptor in `tokio::io::unix::AsyncFd` and do the same on readiness.

use mti_client::Client;
use mti_config::{ConfigFile, TransportConfig};

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).map(std::path::PathBuf::from);
    let transport: TransportConfig = ConfigFile::load(path.as_deref())?.section("transport")?;
    let client = Client::new("imu0", &transport)?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;

    // SAFETY: epoll_create1 has no memory preconditions; the result is checked.
    let ep = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
    anyhow::ensure!(
        ep >= 0,
        "epoll_create1: {}",
        std::io::Error::last_os_error()
    );
    for (fd, token) in [(raw.listener_fd(), 0u64), (filtered.listener_fd(), 1u64)] {
        let mut ev = libc::epoll_event {
            events: libc::EPOLLIN as u32,
            u64: token,
        };
        // SAFETY: `ev` is a valid epoll_event; `fd` stays open while the subscription lives.
        let rc = unsafe { libc::epoll_ctl(ep, libc::EPOLL_CTL_ADD, fd, &mut ev) };
        anyhow::ensure!(rc == 0, "epoll_ctl: {}", std::io::Error::last_os_error());
    }
    let (mut raw_n, mut filtered_n) = (0u64, 0u64);
    let mut events = [libc::epoll_event { events: 0, u64: 0 }; 4];
    while filtered_n < 1000 {
        // SAFETY: `events` holds 4 entries, as passed.
        let n = unsafe { libc::epoll_wait(ep, events.as_mut_ptr(), 4, 1000) };
        anyhow::ensure!(n >= 0, "epoll_wait: {}", std::io::Error::last_os_error());
        if n == 0 {
            println!(
                "no sample for 1 s (publisher: {:?})",
                filtered.publisher_state()?
            );
            continue;
        }
        for ev in &events[..n as usize] {
            let token = ev.u64;
            if token == 0 {
                raw.publisher_state()?; // clears the notifications first: none is lost
                for s in raw.drain() {
                    let _ = s?;
                    raw_n += 1;
                }
            } else {
                filtered.publisher_state()?;
                for s in filtered.drain() {
                    let s = s?;
                    filtered_n += 1;
                    if s.seq % 100 == 0 {
                        println!("filtered seq {} gyr z {:+.5} rad/s", s.seq, s.gyr[2]);
                    }
                }
            }
        }
    }
    println!("raw {raw_n} filtered {filtered_n}; {:?}", filtered.stats());
    // SAFETY: `ep` is our epoll descriptor, closed once.
    unsafe { libc::close(ep) };
    Ok(())
}
