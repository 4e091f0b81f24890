//! Issue 8, sample validation in the client: a sample whose `seq` goes backwards within a
//! session, or whose values are not finite where `present` says they are, is counted and
//! reported, not passed on. Real shared memory: a publisher on its own node in this process,
//! the `mti-client` subscriptions on another.

use anyhow::{Context, Result, ensure};
use mti_client::{Client, ImuSample, Subscription};
use mti_schemas::config::ClientConfig;
use mti_schemas::flags::present;
use mti_schemas::names::Topic;
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_tests::Instance;
use mti_transport::{Delivery, TopicPublisher, create_node, iceoryx_config};
use std::collections::BTreeSet;
use std::time::{Duration, Instant};

const SESSION: u64 = 41;
const SAMPLES: u64 = 301;

/// What the publisher sent: every seq with whether its present values are finite.
fn raw_stream() -> Vec<(RawImuSample, bool)> {
    let mut out = Vec::new();
    for seq in 0..SAMPLES {
        let mut s = RawImuSample {
            seq,
            session: SESSION,
            present: present::INERTIAL | present::PACKET_COUNTER,
            acc: [0.1, -0.2, 9.81],
            gyr: [1e-3, 2e-3, -3e-3],
            ..RawImuSample::default()
        };
        let mut valid = true;
        if seq % 7 == 3 {
            s.acc[1] = f64::NAN;
            valid = false;
        }
        if seq % 13 == 0 {
            s.gyr[2] = f64::NEG_INFINITY;
            valid = false;
        }
        // not present, so not checked: a NaN there is no fault
        if seq % 5 == 1 {
            s.temperature = f64::NAN;
            s.quat = [f64::INFINITY; 4];
        }
        // present and infinite
        if seq % 17 == 9 {
            s.present |= present::TEMPERATURE;
            s.temperature = f64::INFINITY;
            valid = false;
        }
        out.push((s, valid));
    }
    out
}

/// Every sample `sub` delivers until `last_seq` arrives (or 10 s pass): (seq, invalid_before).
fn receive_all<T: ImuSample>(sub: &mut Subscription<T>, last_seq: u64) -> Result<Vec<(T, u64)>> {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut got = Vec::new();
    while Instant::now() < deadline {
        if let Some(r) = sub.recv_timeout(Duration::from_millis(100))? {
            got.push((*r, r.invalid_before));
            if r.seq() == last_seq {
                return Ok(got);
            }
        }
    }
    anyhow::bail!("seq {last_seq} did not arrive; got {} samples", got.len())
}

/// A client whose queues hold the whole test stream: it is published before it is read.
fn roomy_client(inst: &Instance) -> Result<Client> {
    let config = ClientConfig {
        buffer_size: 1024,
        ..ClientConfig::default()
    };
    Ok(Client::with_config("imu0", &inst.transport, &config)?)
}

#[test]
fn non_finite_and_backwards_samples_are_withheld_counted_and_reported() -> Result<()> {
    let inst = Instance::new("")?;
    let client = roomy_client(&inst)?;
    let mut checked = client.subscribe_raw()?;
    let mut unchecked = client.subscribe_raw()?;
    unchecked.set_reject_invalid(false);

    let node = create_node(&iceoryx_config(&inst.transport)?, "validation-publisher")?;
    let publisher =
        TopicPublisher::<RawImuSample>::create(&node, "imu0", Topic::Raw, Delivery::Lossless)?;
    let stream = raw_stream();
    // the last one is valid, so it ends the receive loop
    let last = stream.last().context("empty stream")?;
    ensure!(last.1, "the last sample must be valid");
    for (i, (s, _)) in stream.iter().enumerate() {
        publisher.publish(*s, |_| {})?;
        // a duplicate and a sample from the past, both within the session
        if i == 100 {
            publisher.publish(*s, |_| {})?;
            publisher.publish(stream[40].0, |_| {})?;
        }
    }

    let got = receive_all(&mut checked, SAMPLES - 1)?;
    let valid: Vec<u64> = stream
        .iter()
        .filter(|(_, v)| *v)
        .map(|(s, _)| s.seq)
        .collect();
    let invalid_count = SAMPLES - valid.len() as u64;
    ensure!(invalid_count > 40, "the stream must hold invalid samples");
    let got_seqs: Vec<u64> = got.iter().map(|(s, _)| s.seq).collect();
    ensure!(
        got_seqs == valid,
        "delivered {} samples, expected the {} valid ones in order",
        got_seqs.len(),
        valid.len()
    );
    for (s, _) in &got {
        ensure!(
            s.acc.iter().chain(&s.gyr).all(|x| x.is_finite()),
            "seq {} delivered with a non-finite value",
            s.seq
        );
    }
    // each delivered sample reports the invalid ones withheld just before it
    let mut prev: Option<u64> = None;
    for (s, invalid_before) in &got {
        let from = prev.map_or(0, |p| p + 1);
        let withheld = (from..s.seq)
            .filter(|q| stream.get(*q as usize).is_some_and(|(_, v)| !v))
            .count() as u64;
        ensure!(
            *invalid_before == withheld,
            "seq {}: invalid_before {invalid_before}, {withheld} withheld",
            s.seq
        );
        prev = Some(s.seq);
    }
    let stats = checked.stats();
    ensure!(
        (stats.received, stats.missed, stats.invalid, stats.backwards)
            == (valid.len() as u64, 0, invalid_count, 2),
        "stats {stats:?}: expected {} received, 0 missed, {invalid_count} invalid, 2 backwards",
        valid.len()
    );

    // with the check off everything in order arrives, as published
    let all = receive_all(&mut unchecked, SAMPLES - 1)?;
    ensure!(
        all.len() as u64 == SAMPLES && all.iter().all(|(_, i)| *i == 0),
        "unchecked: {} samples",
        all.len()
    );
    ensure!(
        all.iter().filter(|(s, _)| !s.acc[1].is_finite()).count()
            == stream.iter().filter(|(s, _)| !s.acc[1].is_finite()).count(),
        "unchecked: the NaN values must pass through unchanged"
    );
    ensure!(unchecked.stats().invalid == 0 && unchecked.stats().backwards == 2);
    Ok(())
}

#[test]
fn a_filtered_sample_with_a_non_finite_estimate_is_withheld() -> Result<()> {
    let inst = Instance::new("")?;
    let client = roomy_client(&inst)?;
    let mut sub = client.subscribe_filtered()?;
    let node = create_node(&iceoryx_config(&inst.transport)?, "validation-filter")?;
    let publisher = TopicPublisher::<FilteredImuSample>::create(
        &node,
        "imu0",
        Topic::Filtered,
        Delivery::Lossless,
    )?;
    let mut bad = BTreeSet::new();
    for seq in 0..50u64 {
        let mut s = FilteredImuSample {
            seq,
            session: SESSION,
            present: present::INERTIAL,
            alpha: [1.0; 6],
            r_hat: [1e-6; 6],
            ..FilteredImuSample::default()
        };
        match seq % 10 {
            2 => s.r_hat[4] = f64::NAN,
            5 => s.alpha[0] = f64::INFINITY,
            7 => s.gyr[1] = f64::NAN,
            _ => {}
        }
        if matches!(seq % 10, 2 | 5 | 7) {
            bad.insert(seq);
        }
        publisher.publish(s, |_| {})?;
    }
    let got = receive_all(&mut sub, 49)?;
    let seqs: BTreeSet<u64> = got.iter().map(|(s, _)| s.seq).collect();
    let expected: BTreeSet<u64> = (0..50).filter(|q| !bad.contains(q)).collect();
    ensure!(seqs == expected, "delivered {seqs:?}");
    ensure!(sub.stats().invalid == bad.len() as u64, "{:?}", sub.stats());
    ensure!(
        got.iter().map(|(_, i)| i).sum::<u64>() == bad.len() as u64,
        "invalid_before does not add up"
    );
    Ok(())
}
