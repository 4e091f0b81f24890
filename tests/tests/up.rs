//! `mti up`: supervision, clean shutdown, and configuration errors.

use anyhow::Result;
use mti_tests::{Instance, alive, children_of, comm};
use std::time::{Duration, Instant};

/// Waits until a filtered sample arrives, with a client that is dropped before returning.
fn wait_filtered(inst: &Instance, timeout: Duration) -> Result<()> {
    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let deadline = Instant::now() + timeout;
    loop {
        anyhow::ensure!(
            Instant::now() < deadline,
            "no filtered sample within {timeout:?}"
        );
        if sub.recv_timeout(Duration::from_millis(200))?.is_some() {
            return Ok(());
        }
    }
}

fn child_named(up_pid: u32, name: &str) -> Option<u32> {
    children_of(up_pid).into_iter().find(|p| comm(*p) == name)
}

#[test]
fn a_killed_filter_is_restarted_within_a_second_and_subscribers_resume() -> Result<()> {
    let inst = Instance::new("")?;
    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let up = inst.spawn("mti", &["up", "--rate", "200"])?;
    let deadline = Instant::now() + Duration::from_secs(20);
    while sub.recv_timeout(Duration::from_millis(200))?.is_none() {
        anyhow::ensure!(Instant::now() < deadline, "pipeline did not start");
    }
    let old = child_named(up.pid(), "mti-filter")
        .ok_or_else(|| anyhow::anyhow!("no mti-filter child"))?;
    // SAFETY: kill only sends a signal to a pid we just read as our grandchild.
    unsafe { libc::kill(old as libc::pid_t, libc::SIGKILL) };
    let killed = Instant::now();
    while alive(old) {
        std::thread::sleep(Duration::from_millis(1));
    }
    // drain what was published before the kill
    while sub.try_recv()?.is_some() {}
    let resumed = loop {
        anyhow::ensure!(
            killed.elapsed() < Duration::from_secs(5),
            "no filtered sample after the kill"
        );
        if sub.recv_timeout(Duration::from_millis(50))?.is_some() {
            break killed.elapsed();
        }
    };
    let new = child_named(up.pid(), "mti-filter");
    assert!(new.is_some_and(|p| p != old), "a new mti-filter runs");
    assert!(
        resumed < Duration::from_secs(1),
        "filtered samples resumed after {resumed:?}"
    );
    let log = up.log_text();
    for bad in ["stale", "corrupt", "ERROR"] {
        assert!(!log.contains(bad), "`{bad}` in the log:\n{log}"); // text-ok: no error logged
    }
    Ok(())
}

#[test]
fn ctrl_c_stops_everything_cleanly_and_leaves_no_files() -> Result<()> {
    let inst = Instance::new("")?;
    let mut up = inst.spawn("mti", &["up"])?;
    wait_filtered(&inst, Duration::from_secs(20))?;
    let kids = children_of(up.pid());
    assert_eq!(kids.len(), 2, "driver and filter run: {kids:?}");
    up.signal(libc::SIGINT);
    let t = Instant::now();
    let code = up.wait_exit(Duration::from_secs(2))?;
    assert_eq!(code, Some(0));
    assert!(
        t.elapsed() < Duration::from_secs(1),
        "took {:?}",
        t.elapsed()
    );
    for k in kids {
        assert!(!alive(k), "child {k} still runs");
    }
    // our own test client's node is gone too: nothing may be left but the management segment
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(inst.shm_files(), Vec::<String>::new());
    assert_eq!(inst.root_files(), Vec::<std::path::PathBuf>::new());
    Ok(())
}

#[test]
fn bad_configs_are_refused_by_key_and_value_with_nothing_left_running() -> Result<()> {
    // `mti up` checks every section; each binary checks the sections it reads.
    let cases = [
        ("[driver]\nrat = 100.0\n", &["rat"][..], &["mti-driver"][..]),
        (
            "[driver]\nrate = \"fast\"\n",
            &["rate", "fast"][..],
            &["mti-driver"][..],
        ),
        (
            "[driver]\nrate = 0.0\n",
            &["driver.rate", "0"][..],
            &["mti-driver"][..],
        ),
        (
            "[filter]\nalgorithm = \"magic\"\n",
            &["magic"][..],
            &["mti-filter"][..],
        ),
        (
            "[client]\nbuffer_size = 0\n",
            &["client.buffer_size", "0"][..],
            &["mti-filter"][..],
        ),
        (
            "[drivr]\nrate = 1.0\n",
            &["drivr"][..],
            &["mti-driver", "mti-filter"][..],
        ),
    ];
    for (toml, words, bins) in cases {
        let inst = Instance::new(toml)?;
        let mut up = inst.spawn("mti", &["up"])?;
        let pid = up.pid();
        let code = up.wait_exit(Duration::from_secs(5))?;
        assert_ne!(code, Some(0), "accepted {toml:?}");
        let log = up.log_text();
        for w in words {
            assert!(
                log.contains(w), // text-ok: the refusal's message
                "message for {toml:?} does not name `{w}`:\n{log}"
            );
        }
        assert!(log.contains("mti.toml"), "message names the file:\n{log}"); // text-ok: the refusal's message
        assert!(children_of(pid).is_empty());
        assert!(inst.shm_files().is_empty());
        for bin in bins {
            let mut p = inst.spawn(bin, &[])?;
            assert_ne!(
                p.wait_exit(Duration::from_secs(5))?,
                Some(0),
                "{bin} accepted {toml:?}"
            );
        }
    }
    Ok(())
}
