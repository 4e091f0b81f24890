//! One publisher per topic (issue 15): a second `mti-driver` or `mti-filter` for a device is
//! refused within 2 s with an error naming the process that publishes, and leaves it
//! undisturbed; after `kill -9` of the first, a new one takes the topic at once (the dead-node
//! cleanup reclaims the dead publisher's place).

use anyhow::{Context, Result, ensure};
use mti_tests::{Instance, Proc, alive};
use std::time::{Duration, Instant};

/// How long a refused second publisher may take to exit.
const REFUSAL_LIMIT: Duration = Duration::from_secs(2);
/// How long a publisher started after `kill -9` of the first may take to publish.
const RESTART_LIMIT: Duration = Duration::from_secs(5);

/// The session of the first raw sample of a session other than `not`.
fn raw_session(inst: &Instance, not: u64, timeout: Duration) -> Result<u64> {
    let client = inst.client()?;
    let mut sub = client.subscribe_raw()?;
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Some(s) = sub.recv_timeout(Duration::from_millis(100))?
            && s.session != not
        {
            return Ok(s.session);
        }
    }
    anyhow::bail!("no raw sample of a session other than {not:016x} within {timeout:?}")
}

/// Waits for `n` filtered samples received by a subscription created now.
fn filtered_samples(inst: &Instance, n: usize, timeout: Duration) -> Result<()> {
    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let deadline = Instant::now() + timeout;
    let mut got = 0;
    while got < n {
        ensure!(
            Instant::now() < deadline,
            "{got} of {n} filtered samples within {timeout:?}"
        );
        if sub.recv_timeout(Duration::from_millis(100))?.is_some() {
            got += 1;
        }
    }
    Ok(())
}

/// Starts `name` a second time and checks that it exits with a failure status within
/// [`REFUSAL_LIMIT`], its one error line naming `service` and the pid of `holder`.
fn second_is_refused(
    inst: &Instance,
    name: &str,
    args: &[&str],
    holder: &Proc,
    service: &str,
) -> Result<()> {
    let started = Instant::now();
    let mut second = inst.spawn(name, args)?;
    let code = second
        .wait_exit(REFUSAL_LIMIT)
        .with_context(|| format!("a second {name} was not refused"))?;
    let took = started.elapsed();
    ensure!(
        code.is_some_and(|c| c != 0),
        "the second {name} exited with {code:?}"
    );
    let text = second.log_text();
    let prefix = format!("{name}: error: ");
    let line = text
        .lines()
        .find(|l| l.starts_with(&prefix))
        .with_context(|| format!("no `{prefix}` line in {text:?}"))?;
    eprintln!("second {name}: exit {code:?} after {took:?}: {line}");
    let pid = format!("pid {}", holder.pid());
    ensure!(
        line.contains(service) && line.contains(&pid) && line.contains("already published"),
        "the refusal does not name {service} and {pid}: {line}"
    );
    ensure!(alive(holder.pid()), "the first {name} is gone");
    Ok(())
}

#[test]
fn a_second_driver_is_refused_and_a_killed_ones_topic_is_taken_at_once() -> Result<()> {
    let inst = Instance::new("")?;
    let mut first = inst.spawn("mti-driver", &["--rate", "200"])?;
    let session = raw_session(&inst, 0, Duration::from_secs(20))?;
    second_is_refused(
        &inst,
        "mti-driver",
        &["--rate", "200"],
        &first,
        "mti/imu0/raw",
    )?;
    // the first publishes on, alone: what arrives is still its session
    let client = inst.client()?;
    let mut sub = client.subscribe_raw()?;
    for _ in 0..50 {
        let s = sub
            .recv_timeout(Duration::from_secs(2))?
            .context("the first driver stopped publishing")?;
        ensure!(
            s.session == session,
            "a sample of session {:016x} besides the first driver's {session:016x}",
            s.session
        );
    }
    drop(sub);
    drop(client);

    first.signal(libc::SIGKILL);
    first.wait_exit(Duration::from_secs(2))?;
    let started = Instant::now();
    let mut next = inst.spawn("mti-driver", &["--rate", "200"])?;
    let new_session = raw_session(&inst, session, RESTART_LIMIT)?;
    eprintln!(
        "after kill -9: the next driver published after {:?}",
        started.elapsed()
    );
    ensure!(new_session != session);
    ensure!(alive(next.pid()), "the next driver exited");
    next.signal(libc::SIGINT);
    ensure!(next.wait_exit(Duration::from_secs(5))? == Some(0));
    Ok(())
}

#[test]
fn a_second_filter_is_refused_and_a_killed_ones_topic_is_taken_at_once() -> Result<()> {
    let inst = Instance::new("")?;
    let mut driver = inst.spawn("mti-driver", &["--rate", "200"])?;
    let mut first = inst.spawn("mti-filter", &[])?;
    filtered_samples(&inst, 20, Duration::from_secs(20))?;
    second_is_refused(&inst, "mti-filter", &[], &first, "mti/imu0/filtered")?;
    // each filtered sample arrives once: no second filter publishes
    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let mut last: Option<u64> = None;
    for _ in 0..50 {
        let s = sub
            .recv_timeout(Duration::from_secs(2))?
            .context("the first filter stopped publishing")?;
        if let Some(prev) = last {
            ensure!(s.seq > prev, "seq {} after {prev}", s.seq);
        }
        last = Some(s.seq);
    }
    // a second publisher's copies would come as repeated or backward `seq`s
    ensure!(
        sub.stats().backwards == 0,
        "{} samples arrived again",
        sub.stats().backwards
    );
    drop(sub);
    drop(client);

    first.signal(libc::SIGKILL);
    first.wait_exit(Duration::from_secs(2))?;
    let started = Instant::now();
    let mut next = inst.spawn("mti-filter", &[])?;
    filtered_samples(&inst, 20, RESTART_LIMIT)?;
    eprintln!(
        "after kill -9: the next filter published after {:?}",
        started.elapsed()
    );
    ensure!(alive(next.pid()), "the next filter exited");
    for p in [&next, &driver] {
        p.signal(libc::SIGINT);
    }
    ensure!(next.wait_exit(Duration::from_secs(5))? == Some(0));
    ensure!(driver.wait_exit(Duration::from_secs(5))? == Some(0));
    Ok(())
}
