//! The serial path end to end: `mti-emulator` on a pseudo-terminal, `mti-driver
//! --source serial` on its slave, a client on `mti/imu0/raw`. The no-loss-and-stamps tests
//! run the acceptance: the estimator's settle time (three beat periods of the
//! converter's timer against the sample clock plus 10 s, at least 60 s: 60–118 s), then 60 s
//! measured, so 125–183 s each with the start. `SERIAL_SOAK_S=600` measures longer; a value under 60 is a
//! quick check, not the acceptance. `SERIAL_TRACE_DIR=DIR` writes each timing test's samples
//! there (to replay the estimator offline). The other tests run 5–11 s.

use anyhow::{Context, Result};
use mti_schemas::RawImuSample;
use mti_tests::Instance;
use mti_tests::serial::{self, Run, Sent, spawn_driver, spawn_emulator};
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;

/// Starts the emulator (seed 3, `emu` options) and the driver (`driver` options), collects
/// the valid raw samples received for `secs`, stops both.
fn run(emu: &[&str], driver: &[&str], secs: f64) -> Result<Run> {
    Ok(serial::run(&serial::Setup {
        seed: 3,
        emulator: emu,
        driver,
        secs,
        every_published: false,
        stall: None,
    })?)
}

/// Seconds measured after the estimator settled: `SERIAL_SOAK_S`, else the acceptance's 60 s.
fn soak_s() -> f64 {
    std::env::var("SERIAL_SOAK_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .filter(|s: &f64| *s > 0.0)
        .unwrap_or(60.0)
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(((v.len() as f64 - 1.0) * p).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

/// `SERIAL_TRACE_DIR`: one CSV line per sample, `stf,recv_ns,stamp_ns,true_ns`, in
/// `DIR/serial-{rate}hz-{burst_ms}ms-{pid}-{t}.csv`, to replay the stamp estimator offline.
fn write_trace(
    dir: &std::path::Path,
    rate: u32,
    burst_ms: u32,
    s: &[RawImuSample],
    by_stf: &HashMap<u32, &Sent>,
) -> Result<()> {
    use std::io::Write;
    std::fs::create_dir_all(dir)?;
    let t = s.first().map_or(0, |x| x.recv_ns);
    let path = dir.join(format!(
        "serial-{rate}hz-{burst_ms}ms-{}-{t}.csv",
        std::process::id()
    ));
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
    for x in s {
        let truth = by_stf
            .get(&(x.sample_time_fine as u32))
            .map_or(0, |t| t.t_ns);
        writeln!(
            f,
            "{},{},{},{truth}",
            x.sample_time_fine, x.recv_ns, x.stamp_ns
        )?;
    }
    f.flush()?;
    eprintln!("trace: {}", path.display());
    Ok(())
}

/// The timing tests run one at a time: each is a real-time pair of processes whose stamp
/// errors are scheduling latencies, and two of them side by side on 2 cores measure each other.
static TIMING: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// No loss at `rate` over the whole run, and the stamp errors against the true sample
/// instants with `burst_ms` converter bursts: p99 under `limit_ns` over the [`soak_s`] seconds
/// after `settle_s`.
fn no_loss_and_stamps(rate: u32, burst_ms: u32, settle_s: f64, limit_ns: f64) -> Result<()> {
    // a test that failed while holding the lock must not fail the others
    let _one_at_a_time = TIMING
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let rate_s = rate.to_string();
    let burst_s = burst_ms.to_string();
    // Startup (emulator, handshake) takes a few seconds before the first sample; the settle
    // time counts from the first sample.
    let secs = settle_s + soak_s() + 5.0;
    let r = run(
        &["--baud", "921600", "--burst-ms", &burst_s, "--rate", "100"],
        &["--baud", "921600", "--rate", &rate_s],
        secs,
    )?;
    let s = &r.samples;
    anyhow::ensure!(
        s.len() as f64 > 0.9 * (settle_s + soak_s()) * f64::from(rate),
        "only {} samples at {rate} Hz; driver log:\n{}",
        s.len(),
        r.driver_log
    );
    let by_stf: HashMap<u32, &Sent> = r.sent.iter().map(|x| (x.stf, x)).collect();
    if let Some(dir) = std::env::var_os("SERIAL_TRACE_DIR") {
        write_trace(&PathBuf::from(dir), rate, burst_ms, s, &by_stf)?;
    }
    for w in s.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1, "seq gap at {rate} Hz");
        assert_eq!(
            w[1].packet_counter,
            w[0].packet_counter + 1,
            "lost frame at {rate} Hz; emulator log:\n{}",
            r.emulator_log
        );
        assert_eq!(
            w[1].sample_time_fine - w[0].sample_time_fine,
            u64::from(10_000 / rate)
        );
        assert!(w[1].stamp_ns > w[0].stamp_ns);
    }
    assert_eq!(r.stats.lost_frames, 0);
    // Every frame the emulator sent between the first and last sample arrived.
    let first = s[0].sample_time_fine as u32;
    let last = s[s.len() - 1].sample_time_fine as u32;
    let sent_in: Vec<_> = r
        .sent
        .iter()
        .skip_while(|x| x.stf != first)
        .take_while(|x| x.stf != last)
        .collect();
    assert_eq!(
        sent_in.len() + 1,
        s.len(),
        "frames sent vs samples received"
    );
    // Stamp error once the estimator settled.
    let t0 = s[0].recv_ns;
    let settled = t0 + (settle_s * 1e9) as u64;
    let mut errs = Vec::new();
    for x in s.iter().filter(|x| x.recv_ns > settled) {
        let truth = by_stf
            .get(&(x.sample_time_fine as u32))
            .context("a sample the emulator did not send")?;
        assert_eq!(truth.pc, x.packet_counter as u16);
        errs.push((x.stamp_ns as f64 - truth.t_ns as f64).abs());
    }
    let measured_s = s
        .last()
        .map_or(0.0, |x| x.recv_ns.saturating_sub(settled) as f64 / 1e9);
    anyhow::ensure!(
        measured_s >= soak_s() - 1.0,
        "only {measured_s:.1} s measured after settling at {rate} Hz"
    );
    let p50 = percentile(errs.clone(), 0.5);
    let p99 = percentile(errs.clone(), 0.99);
    let measured = errs.len();
    let max = percentile(errs, 1.0);
    let delay: Vec<f64> = s
        .iter()
        .filter_map(|x| {
            let t = by_stf.get(&(x.sample_time_fine as u32))?;
            Some(x.recv_ns as f64 - t.t_ns as f64)
        })
        .collect();
    let late = r.emulator.lateness;
    eprintln!(
        "{rate} Hz, {burst_ms} ms bursts: {} samples, {} measured over {measured_s:.0} s after {settle_s:.0} s: \
         |stamp − truth| p50 {:.1} µs p99 {:.1} µs max {:.1} µs; arrival delay p50 {:.0} µs max {:.0} µs; \
         emulator's waits late p50 {} µs p99 {} µs max {} µs",
        s.len(),
        measured,
        p50 / 1e3,
        p99 / 1e3,
        max / 1e3,
        percentile(delay.clone(), 0.5) / 1e3,
        percentile(delay, 1.0) / 1e3,
        late.p50_ns / 1_000,
        late.p99_ns / 1_000,
        late.max_ns / 1_000
    );
    // A starved rig measures the host, not the estimator: hold it to the starved bound only.
    let limit_ns = if late.p50_ns >= STARVED_LATE_P50_NS {
        eprintln!(
            "the emulator ended half its waits {} µs or more late: the host starved the rig, \
             so the bound is {:.0} µs, not {:.0} µs",
            late.p50_ns / 1_000,
            STARVED_P99_NS / 1e3,
            limit_ns / 1e3
        );
        limit_ns.max(STARVED_P99_NS)
    } else {
        limit_ns
    };
    assert!(p99 < limit_ns, "p99 stamp error {p99} ns at {rate} Hz");
    Ok(())
}

/// When the rig itself was starved of CPU: the emulator, which sleeps to a margin before
/// each due instant and spins the rest, ended half of its waits this late or later. Its
/// device then no longer keeps time, and every late write reaches the driver as delay that no
/// estimator can see. On a host that gives the rig its two CPUs the median is 0 µs, even with
/// two CPU hogs beside it; with the rig pinned to one CPU (`taskset -c 0`) it was 34 µs, and
/// 29 µs on the CI machine whose 100 Hz run failed (RELIABILITY.md, "Timing of the emulated
/// line").
const STARVED_LATE_P50_NS: u64 = 10_000;

/// The bound on a starved rig, ns: a fifth of the 100 Hz sawtooth's 2 ms height, four fifths
/// of the 400 Hz one's 0.5 ms. An estimator that did not rest on the bottoms, or rested on a
/// wrong window, is still caught; the host's latency at the bottoms (156 µs p99 on one CPU,
/// 252 µs on that CI machine) is not counted against it.
const STARVED_P99_NS: f64 = 400_000.0;

/// The emulator's converter: a 16 ms latency timer on a crystal 35 ppm slow, against a device
/// clock 20 ppm fast (`emulator/src/link.rs`).
const TIMER_NS: u64 = 16_000_000;
const RELATIVE_DRIFT: f64 = 55e-6;

/// Beat period of the converter's timer against the sample period at `rate`, s: the
/// smallest arrival delay in a window is up to gcd(16 ms, sample period) (2 ms at 100 Hz,
/// 0.5 ms at 400 Hz, 1 ms at 1000 Hz) and sweeps down to the transport floor once per
/// `gcd / relative drift` (36 s, 9 s, 18 s).
fn beat_s(rate: u32) -> f64 {
    let gcd = |mut a: u64, mut b: u64| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    gcd(TIMER_NS, 1_000_000_000 / u64::from(rate)) as f64 / 1e9 / RELATIVE_DRIFT
}

/// When the stamp estimator has settled with 16 ms bursts at `rate`, s after the first
/// sample: its line rests on the sawtooth's bottoms (`driver/src/source/clock.rs`), firm once
/// three of them span 25 s, so that one spoiled bottom does not tilt it: at most three beat
/// periods at 100 Hz, less at 400 and 1000 Hz; so three beat periods plus 10 s, at least 60 s.
/// 118 s at 100 Hz, 60 s at 400 Hz, 64 s at 1000 Hz.
fn burst_settle_s(rate: u32) -> f64 {
    (3.0 * beat_s(rate) + 10.0).max(60.0)
}

/// The bound, asserted on every run whose rig kept its time (see
/// [`STARVED_LATE_P50_NS`]): p99 of `|stamp − true sample instant|` under
/// 100 µs. What remains after settling is the smallest pty + scheduler latency the bottoms
/// see, a bias no estimator can see from the host: 40–60 µs p99 replayed from runs on a
/// machine loaded to a load average of 7 (`SERIAL_TRACE_DIR`), before the emulator spun to its
/// due instants (`emulator/src/waker.rs`), which took its own wake-up latency out.
const STAMP_P99_NS: f64 = 100_000.0;

#[test]
fn no_loss_and_stamps_within_100_us_at_100_hz_in_16_ms_bursts() -> Result<()> {
    no_loss_and_stamps(100, 16, burst_settle_s(100), STAMP_P99_NS)
}

#[test]
fn no_loss_and_stamps_within_100_us_at_400_hz_in_16_ms_bursts() -> Result<()> {
    no_loss_and_stamps(400, 16, burst_settle_s(400), STAMP_P99_NS)
}

#[test]
fn no_loss_and_stamps_within_100_us_at_1000_hz_in_16_ms_bursts() -> Result<()> {
    no_loss_and_stamps(1000, 16, burst_settle_s(1000), STAMP_P99_NS)
}

/// Without a converter every 1 s window holds a tight minimum, so the estimator settles in a
/// few windows; the error is then the smallest pty + scheduler latency, a bias no estimator
/// can see from the host (35–75 µs p99 measured with two to four serial tests at once on 2
/// cores loaded by other work; the bound leaves margin against CI load).
#[test]
fn stamps_within_150_us_without_bursts() -> Result<()> {
    no_loss_and_stamps(400, 0, 5.0, 150_000.0)
}

#[test]
fn corrupted_and_dropped_frames_are_counted_and_the_rest_published() -> Result<()> {
    let r = run(
        &[
            "--baud",
            "921600",
            "--corrupt-rate",
            "0.01",
            "--drop-rate",
            "0.005",
        ],
        &["--baud", "921600", "--rate", "400"],
        8.0,
    )?;
    let s = &r.samples;
    anyhow::ensure!(
        s.len() > 1500,
        "only {} samples:\n{}",
        s.len(),
        r.driver_log
    );
    let got: HashMap<u32, &RawImuSample> =
        s.iter().map(|x| (x.sample_time_fine as u32, x)).collect();
    let first = s[0].sample_time_fine as u32;
    let last = s[s.len() - 1].sample_time_fine as u32;
    let window: Vec<&Sent> = r
        .sent
        .iter()
        .skip_while(|x| x.stf != first)
        .take_while(|x| x.stf != last)
        .collect();
    let (mut untouched, mut bad) = (0, 0);
    for x in &window {
        if x.corrupted || x.dropped {
            bad += 1;
            assert!(!got.contains_key(&x.stf), "a corrupted frame was published");
        } else {
            untouched += 1;
            assert!(got.contains_key(&x.stf), "untouched frame {x:?} missing");
        }
    }
    assert!(bad > 10, "only {bad} faults injected");
    for w in s.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1);
    }
    let lost = r.stats.lost_frames;
    let counter_gaps: u64 = s
        .windows(2)
        .map(|w| w[1].packet_counter - w[0].packet_counter - 1)
        .sum();
    assert_eq!(counter_gaps, bad, "PacketCounter gaps vs faults injected");
    assert_eq!(lost, bad, "lost_frames vs faults injected");
    let bad_sums = r.stats.bad_checksums + r.stats.bad_headers;
    assert!(bad_sums > 0);
    assert!(!r.driver_log.contains("panicked")); // text-ok: no panic
    eprintln!(
        "corruption: {untouched} untouched frames all published, {bad} corrupted/dropped = \
         {lost} lost_frames, {bad_sums} bad checksums+headers"
    );
    Ok(())
}

#[test]
fn an_unplugged_device_is_reopened_and_the_gap_is_counted() -> Result<()> {
    let r = run(
        &[
            "--baud",
            "921600",
            "--unplug-after",
            "5",
            "--unplug-for",
            "3",
        ],
        &["--baud", "921600", "--rate", "200"],
        11.0,
    )?;
    let s = &r.samples;
    for w in s.windows(2) {
        assert_eq!(
            w[1].seq,
            w[0].seq + 1,
            "seq is contiguous across the outage"
        );
        assert_eq!(w[1].session, w[0].session, "no restart");
    }
    let gaps: Vec<_> = s
        .windows(2)
        .filter(|w| w[1].packet_counter > w[0].packet_counter + 1)
        .collect();
    assert_eq!(gaps.len(), 1, "one gap: {:?}", gaps.len());
    let (before, after) = (gaps[0][0], gaps[0][1]);
    let missing = after.packet_counter - before.packet_counter - 1;
    let unplugged = r.sent.iter().filter(|x| x.unplugged).count() as u64;
    assert!(
        missing >= unplugged,
        "{missing} missing < {unplugged} unplugged"
    );
    assert_eq!(r.stats.lost_frames, missing);
    // The device returned with the first frame produced after the unplugged ones.
    let back = r
        .sent
        .iter()
        .skip_while(|x| !x.unplugged)
        .find(|x| !x.unplugged)
        .context("the device never returned")?;
    let reconnect_s = (after.recv_ns as f64 - back.t_ns as f64) / 1e9;
    eprintln!(
        "unplug: {unplugged} frames while unplugged, {missing} missing in PacketCounter, \
         publishing again {reconnect_s:.3} s after the device returned"
    );
    assert!(reconnect_s < 2.0, "took {reconnect_s} s");
    assert!(r.stats.reconnects >= 1, "{:?}", r.stats);
    assert!(r.emulator.replugs >= 1, "{:?}", r.emulator);
    Ok(())
}

#[test]
fn an_output_the_baud_rate_cannot_carry_stops_the_driver_with_the_reason() -> Result<()> {
    let inst = Instance::new("")?;
    let (_emulator, link) = spawn_emulator(&inst, &["--baud", "115200"])?;
    let mut drv = spawn_driver(&inst, &link, &["--baud", "115200", "--rate", "1000"])?;
    let code = drv.wait_exit(Duration::from_secs(15))?;
    let log = drv.log_text();
    assert_eq!(code, Some(1), "{log}");
    assert!(log.contains("error 41 (DataOverflow)"), "{log}"); // text-ok: the refusal's message
    assert!(log.contains("raise the baud rate"), "{log}"); // text-ok: the refusal's message
    assert!(log.contains("115200 Bd"), "{log}"); // text-ok: the refusal's message
    Ok(())
}

#[test]
fn the_driver_probes_the_baud_rate_and_resets_a_device_that_ignores_go_to_config() -> Result<()> {
    let r = run(
        &["--baud", "460800", "--ignore-goto-config", "10"],
        &["--rate", "100"],
        5.0,
    )?;
    assert!(r.samples.len() > 100, "{}", r.driver_log);
    // the device rebooted on the driver's Reset (its GoToConfig were ignored), and the
    // driver found it at 460800 Bd
    assert!(r.emulator.resets >= 1, "{:?}\n{}", r.emulator, r.driver_log);
    let baud = r.device_info.as_ref().and_then(|m| m.get("baud"));
    assert_eq!(baud.map(String::as_str), Some("460800"), "{}", r.driver_log);
    Ok(())
}
