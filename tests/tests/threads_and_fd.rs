//! Threads and event loops (issue 17): a subscription used from a second thread (the `Send`
//! handle `SubscriptionThread`) and one driven by its listener's file descriptor in an `epoll`
//! loop each receive every sample of a live driver.

use anyhow::{Context, Result, ensure};
use mti_client::SubscriptionThread;
use mti_schemas::RawImuSample;
use mti_schemas::config::ClientConfig;
use mti_tests::Instance;
use std::time::{Duration, Instant};

const COUNT: u64 = 1000;

/// The seqs must be 0..COUNT, each once, in order.
fn assert_every_sample(seqs: &[u64], who: &str) {
    assert_eq!(
        seqs.len() as u64,
        COUNT,
        "{who} received {} samples",
        seqs.len()
    );
    for (i, s) in seqs.iter().enumerate() {
        assert_eq!(*s, i as u64, "{who}: sample {i} has seq {s}");
    }
}

#[test]
fn a_second_thread_and_an_epoll_loop_each_receive_every_sample() -> Result<()> {
    let inst = Instance::new("")?;
    let config = ClientConfig {
        buffer_size: 4096,
        ..ClientConfig::default()
    };
    // both subscribe before the driver starts, so every sample from seq 0 is theirs
    let mut handle =
        SubscriptionThread::<RawImuSample>::spawn("imu0", &inst.transport, &config, 64)?;
    let client = mti_client::Client::with_config("imu0", &inst.transport, &config)?;
    let mut sub = client.subscribe_raw()?;
    let consumer = std::thread::spawn(move || -> Result<(Vec<u64>, u64)> {
        let mut seqs = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(30);
        while (seqs.len() as u64) < COUNT && Instant::now() < deadline {
            if let Some(d) = handle.recv_timeout(Duration::from_millis(100))? {
                seqs.push(d.sample.seq);
            }
        }
        Ok((seqs, handle.stats().missed))
    });

    let _driver = inst.spawn(
        "mti-driver",
        &[
            "--rate",
            "500",
            "--seed",
            "21",
            "--count",
            &COUNT.to_string(),
        ],
    )?;

    // SAFETY: epoll_create1 has no memory preconditions; the result is checked.
    let ep = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
    ensure!(ep >= 0, "epoll_create1");
    let mut ev = libc::epoll_event {
        events: libc::EPOLLIN as u32,
        u64: 7,
    };
    // SAFETY: `ev` is valid; the descriptor lives as long as `sub`, beyond the loop.
    let rc = unsafe { libc::epoll_ctl(ep, libc::EPOLL_CTL_ADD, sub.listener_fd(), &mut ev) };
    ensure!(rc == 0, "epoll_ctl");
    let mut seqs = Vec::new();
    let mut wakeups = 0u64;
    let deadline = Instant::now() + Duration::from_secs(30);
    while (seqs.len() as u64) < COUNT && Instant::now() < deadline {
        let mut out = [libc::epoll_event { events: 0, u64: 0 }; 1];
        // SAFETY: `out` holds one entry, as passed.
        let n = unsafe { libc::epoll_wait(ep, out.as_mut_ptr(), 1, 1000) };
        ensure!(n >= 0, "epoll_wait");
        if n == 0 {
            continue;
        }
        let token = out[0].u64;
        assert_eq!(token, 7);
        wakeups += 1;
        sub.publisher_state()?;
        for s in sub.drain() {
            seqs.push(s?.seq);
        }
    }
    // SAFETY: our descriptor, closed once.
    unsafe { libc::close(ep) };
    assert_every_sample(&seqs, "the epoll loop");
    assert_eq!(sub.stats().missed, 0);
    // reading the notifications re-arms the descriptor: at most one wake-up per sample (a
    // level-triggered descriptor left readable would wake the loop without end)
    assert!(
        (1..=COUNT + 8).contains(&wakeups),
        "{wakeups} wake-ups for {COUNT} samples"
    );

    let (thread_seqs, thread_missed) = consumer
        .join()
        .map_err(|_| anyhow::anyhow!("the consumer thread panicked"))??;
    assert_every_sample(&thread_seqs, "the second thread");
    assert_eq!(thread_missed, 0);
    let _ = sub.try_recv().context("a receive after the driver ended")?;
    Ok(())
}
