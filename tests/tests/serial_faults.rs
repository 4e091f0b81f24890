//! The serial fault matrix (issue 8, acceptance 3): the real `mti-emulator --pty`
//! injects every serial-line fault it has, the real `mti-driver --source serial` reads it, a
//! client in this process records every raw sample published. Asserted per run: no panic,
//! every frame the emulator logged as clean was published, nothing else was (matched by
//! PacketCounter and SampleTimeFine, in order, `seq` without a gap), and the driver's
//! counters on `mti/imu0/stats` equal what the emulator's typed frame log (`SentFrame`) says:
//! - `published` and `samples` = the samples received, each a clean frame of the log;
//! - `lost_frames` = the frames between the first and the last published sample that were
//!   not clean (dropped, corrupted, a byte deleted, lost to an unplug), exactly, and so are
//!   the PacketCounter gaps;
//! - without unplugs, `bad_checksums`, `bad_headers` and `bytes_skipped` equal what a
//!   conforming decoder counts over the bytes written (the emulator logs it per frame)
//!   up to the last published frame, plus at most what was written after it;
//! - with unplugs, those counts are at least what was written on the frames that got
//!   through, `reconnects` = the unplugs, and every outage is exactly one PacketCounter gap.
//!
//! Runs: line faults at 400 Hz for 20 s; floods of garbage at 200 Hz for 12 s; an
//! unplug/replug loop with the line faults on for 18 s. About 25 s each, run side by side.

use anyhow::{Context, Result, bail, ensure};
use mti_tests::serial::{self, Run, Sent};
use std::collections::{BTreeSet, HashMap};

/// Starts the emulator (seed `seed`, `emu` options) and the driver at 921600 Bd and `rate`
/// Hz, records every raw sample published for `secs`, stops the driver, then the emulator.
fn run(seed: u64, emu: &[&str], rate: u32, secs: f64) -> Result<Run> {
    run_stalled(seed, emu, rate, secs, None)
}

/// [`run`], the driver held off the CPU as [`serial::Setup::stall`] says.
fn run_stalled(
    seed: u64,
    emu: &[&str],
    rate: u32,
    secs: f64,
    stall: Option<(f64, f64)>,
) -> Result<Run> {
    let mut emulator = vec!["--baud", "921600"];
    emulator.extend_from_slice(emu);
    let rate_s = rate.to_string();
    Ok(serial::run(&serial::Setup {
        seed,
        emulator: &emulator,
        driver: &["--baud", "921600", "--rate", &rate_s],
        secs,
        every_published: true,
        stall,
    })?)
}

/// What a run showed, for the report line and the per-test checks.
struct Matrix {
    /// Log index of every published sample, in order.
    idx: Vec<usize>,
    /// Frames between the first and the last published one (inclusive) not published.
    lost: u64,
    /// Per fault, frames hit within that span.
    corrupted: u64,
    dropped: u64,
    byte_dropped: u64,
    false_preambles: u64,
    garbage_floods: u64,
    /// Split offsets of the published frames.
    split_offsets: BTreeSet<u64>,
}

/// The checks every run gets: no panic, every clean frame in the span published, nothing
/// else, `seq` contiguous in one session, `lost_frames` and the PacketCounter gaps exact.
fn check_matrix(r: &Run) -> Result<Matrix> {
    for (who, log) in [("driver", &r.driver_log), ("emulator", &r.emulator_log)] {
        ensure!(!log.contains("panicked"), "the {who} panicked:\n{log}"); // text-ok: no panic
    }
    let unsettled = r.emulator.unsettled;
    ensure!(
        unsettled == 0,
        "the emulator could not keep {unsettled} faults unambiguous:\n{}",
        r.emulator_log
    );
    let frames = r.emulator.frames;
    ensure!(
        frames == r.sent.len() as u64,
        "the emulator made {frames} frames, logged {}",
        r.sent.len()
    );
    let s = &r.samples;
    ensure!(!s.is_empty(), "nothing published:\n{}", r.driver_log);
    for w in s.windows(2) {
        ensure!(
            w[1].seq == w[0].seq + 1,
            "seq gap {} → {}",
            w[0].seq,
            w[1].seq
        );
        ensure!(w[1].session == w[0].session, "a new driver session");
    }
    let by_key: HashMap<(u16, u32), usize> = r
        .sent
        .iter()
        .enumerate()
        .map(|(i, x)| ((x.pc, x.stf), i))
        .collect();
    ensure!(by_key.len() == r.sent.len(), "a (pc, stf) logged twice");
    // Every published sample is a frame the emulator sent clean, in the order sent.
    let mut idx = Vec::with_capacity(s.len());
    for x in s {
        let key = (x.packet_counter as u16, x.sample_time_fine as u32);
        let &i = by_key
            .get(&key)
            .with_context(|| format!("published a frame the emulator never made: {key:?}"))?;
        let f = &r.sent[i];
        ensure!(f.clean(), "published a frame that was not clean: {f:?}");
        if let Some(&prev) = idx.last() {
            ensure!(
                i > prev,
                "published out of order: log line {i} after {prev}"
            );
        }
        idx.push(i);
    }
    // Every clean frame between the first and the last published one was published.
    let (first, last) = (idx[0], idx[idx.len() - 1]);
    let published: BTreeSet<usize> = idx.iter().copied().collect();
    let missing: Vec<&Sent> = (first..=last)
        .filter(|i| r.sent[*i].clean() && !published.contains(i))
        .map(|i| &r.sent[i])
        .collect();
    ensure!(
        missing.is_empty(),
        "{} clean frames not published, e.g. {:?}",
        missing.len(),
        &missing[..missing.len().min(5)]
    );
    let span = &r.sent[first..=last];
    let lost = (span.len() - s.len()) as u64;
    let gaps: u64 = s
        .windows(2)
        .map(|w| w[1].packet_counter - w[0].packet_counter - 1)
        .sum();
    ensure!(
        gaps == lost,
        "PacketCounter gaps {gaps} vs {lost} frames lost"
    );
    // the driver's counters on mti/imu0/stats against the frame log: every sample it made
    // from a frame was published, and every one published is a clean frame of the log
    ensure!(
        r.stats.published == s.len() as u64 && r.stats.samples == s.len() as u64,
        "driver published {} samples {} vs {} clean frames received",
        r.stats.published,
        r.stats.samples,
        s.len()
    );
    let lost_frames = r.stats.lost_frames;
    ensure!(
        lost_frames == lost,
        "driver lost_frames {lost_frames} vs {lost} frames not clean"
    );
    let n = |f: fn(&Sent) -> bool| span.iter().filter(|x| f(x)).count() as u64;
    Ok(Matrix {
        lost,
        corrupted: n(|x| x.corrupted),
        dropped: n(|x| x.dropped),
        byte_dropped: n(|x| x.byte_dropped),
        false_preambles: n(|x| x.false_preamble > 0),
        garbage_floods: n(|x| x.garbage > 0),
        split_offsets: idx.iter().map(|&i| r.sent[i].split).collect(),
        idx,
    })
}

fn sum(frames: &[Sent]) -> [u64; 3] {
    frames.iter().fold([0; 3], |a, x| {
        let c = x.counts();
        [a[0] + c[0], a[1] + c[1], a[2] + c[2]]
    })
}

/// The driver's decoder counts from `mti/imu0/stats`: bytes skipped, bad checksums, bad
/// headers.
fn driver_counts(r: &Run) -> [u64; 3] {
    [
        r.stats.bytes_skipped,
        r.stats.bad_checksums,
        r.stats.bad_headers,
    ]
}

/// Bytes of the longest frame the fault tests write (their MTData2 frames are 77 bytes).
const FRAME_BYTES_MAX: u64 = 256;

/// Without unplugs: the driver's decoder counts equal the emulator's up to the last published
/// frame, plus at most what was written after it (read before the driver stopped, or not).
fn check_counts_exact(r: &Run, m: &Matrix, period_ticks: u32) -> Result<[u64; 3]> {
    let first = m.idx[0];
    ensure!(
        r.sent.iter().skip_while(|x| !x.unread).all(|x| x.unread),
        "a frame read after one that was not"
    );
    let last = m.idx[m.idx.len() - 1];
    // The measurement the driver started: the frames back from the first published one
    // while SampleTimeFine steps by one period. Earlier frames were made before the driver
    // set the device up (it started measuring at power-up), maybe while no one read.
    let mut start = first;
    while start > 0 && r.sent[start].stf.wrapping_sub(r.sent[start - 1].stf) == period_ticks {
        start -= 1;
    }
    let lo = sum(&r.sent[start..=last]);
    // What was written after the last published frame and read before the driver stopped:
    // the writes read whole, and the first one not read whole (maybe read in part).
    let tail = r.sent.get(last + 1..).unwrap_or_default();
    let whole = tail.iter().take_while(|x| !x.unread).count();
    let read_after = tail.get(..(whole + 1).min(tail.len())).unwrap_or_default();
    let after = sum(read_after);
    let before = sum(&r.sent[..start]);
    // Frames from before the set-up: their bytes, and replies' settling bytes, may count.
    let slack = if start > 0 { [1024, 16, 16] } else { [0; 3] };
    let got = driver_counts(r);
    // A host that did not read in time loses bytes on the line (the pty's 20 KiB filled up:
    // a driver held off the CPU for about half a second). What it then skipped cannot be
    // predicted: the lost writes' own counts never happen, the write after each may have
    // resolved bytes of the lost one, and a write cut short is skipped in part. Those frames
    // are damaged ones in the matrix; here the counts become bounds: at least those of the
    // other writes, at most all plus every byte of the lost writes and one bad checksum and
    // header each.
    let counted = &r.sent[start..last + 1 + read_after.len()];
    let lost_on_line: Vec<usize> = (0..counted.len())
        .filter(|&i| counted[i].line_dropped)
        .collect();
    let (lo, extra) = if lost_on_line.is_empty() {
        (lo, [0; 3])
    } else {
        let near_loss = |i: usize| lost_on_line.iter().any(|&d| i == d || i == d + 1);
        let kept: Vec<Sent> = counted[..=last - start]
            .iter()
            .enumerate()
            .filter(|(i, _)| !near_loss(*i))
            .map(|(_, x)| *x)
            .collect();
        let n = lost_on_line.len() as u64;
        let bytes: u64 = lost_on_line
            .iter()
            .map(|&i| counted[i].garbage + counted[i].false_preamble + FRAME_BYTES_MAX)
            .sum();
        eprintln!(
            "note: {n} frames lost on the line (the driver did not read in time): decoder \
             counts checked as bounds"
        );
        let kept = sum(&kept);
        // hi = all the writes' counts plus the lost writes' worst case
        let worst = [bytes, n, n];
        (kept, std::array::from_fn(|k| lo[k] - kept[k] + worst[k]))
    };
    for (k, name) in ["bytes_skipped", "bad_checksums", "bad_headers"]
        .iter()
        .enumerate()
    {
        let hi = lo[k] + extra[k] + after[k] + before[k] + slack[k];
        ensure!(
            lo[k] <= got[k] && got[k] <= hi,
            "driver {name} {} not in [{}, {hi}] (emulator: {} up to the last published frame, \
             {} after it, {} before the set-up)",
            got[k],
            lo[k],
            lo[k],
            after[k],
            before[k]
        );
    }
    if start > 0 {
        eprintln!("note: {start} frames before the driver set the device up");
    }
    eprintln!(
        "decoder counts [skipped, bad checksums, bad headers]: driver {got:?}, emulator {lo:?} \
         up to the last published frame, {after:?} read after it"
    );
    Ok(got)
}

/// The split offsets of the published frames cover 1 … (frame length − 1) − 1: every cut.
fn check_every_cut(m: &Matrix) -> Result<()> {
    let max = m.split_offsets.last().copied().unwrap_or(0);
    let want: BTreeSet<u64> = (1..=max).collect();
    ensure!(max >= 60, "split offsets only up to {max}");
    ensure!(
        m.split_offsets == want,
        "published frames miss split offsets {:?}",
        want.difference(&m.split_offsets).collect::<Vec<_>>()
    );
    Ok(())
}

/// The emulator options of the line-fault runs: 2 % corrupted, 1 % dropped, 2 % with a byte
/// deleted, 5 % behind a false preamble, 5 % behind up to 256 bytes of garbage, every frame
/// written in two parts.
const LINE_FAULTS: [&str; 13] = [
    "--corrupt-rate",
    "0.02",
    "--drop-rate",
    "0.01",
    "--drop-bytes-rate",
    "0.02",
    "--false-preamble-rate",
    "0.05",
    "--garbage-rate",
    "0.05",
    "--garbage-max",
    "256",
    "--split-writes",
];

#[test]
fn line_faults_lose_only_the_damaged_frames_and_are_counted_exactly() -> Result<()> {
    let rate = 400;
    let r = run(21, &LINE_FAULTS, rate, 20.0)?;
    let m = check_matrix(&r)?;
    ensure!(
        r.samples.len() > 6000,
        "only {} samples at {rate} Hz:\n{}",
        r.samples.len(),
        r.driver_log
    );
    for (name, n, min) in [
        ("corrupted", m.corrupted, 80),
        ("dropped", m.dropped, 40),
        ("byte_dropped", m.byte_dropped, 80),
        ("false_preamble", m.false_preambles, 200),
        ("garbage", m.garbage_floods, 200),
    ] {
        ensure!(n >= min, "only {n} frames {name} (want ≥ {min})");
    }
    check_every_cut(&m)?;
    let got = check_counts_exact(&r, &m, 10_000 / rate)?;
    ensure!(
        got[1] > 200 && got[2] > 30,
        "few bad checksums or headers: {got:?}"
    );
    eprintln!(
        "line faults: {} published, {} lost = {} corrupted + {} dropped + {} byte-dropped \
         (overlaps counted once); {} false preambles, {} garbage floods, cuts 1..={}; driver: \
         {} bytes skipped, {} bad checksums, {} bad headers",
        r.samples.len(),
        m.lost,
        m.corrupted,
        m.dropped,
        m.byte_dropped,
        m.false_preambles,
        m.garbage_floods,
        m.split_offsets.last().copied().unwrap_or(0),
        got[0],
        got[1],
        got[2]
    );
    Ok(())
}

/// A host that stops reading: the driver held off the CPU for 1.5 s at 400 Hz with the line
/// faults on. The pty fills (20 KiB, about half a second of this stream) and the emulator
/// loses the rest on the line. Afterwards every clean frame is published again, the line's
/// losses are among the damaged frames the driver counts in `lost_frames`, and the decoder
/// counts stay within their bounds.
#[test]
fn a_stalled_host_loses_only_what_the_line_dropped_and_resumes() -> Result<()> {
    let rate = 400;
    let r = run_stalled(24, &LINE_FAULTS, rate, 16.0, Some((6.0, 1.5)))?;
    let m = check_matrix(&r)?;
    let first = m.idx[0];
    let last = m.idx[m.idx.len() - 1];
    let on_line = r.sent[first..=last]
        .iter()
        .filter(|x| x.line_dropped)
        .count();
    // 600 frames are made during the stall; the pty holds about a third of them
    ensure!(
        (150..=650).contains(&on_line),
        "{on_line} frames lost on the line in a 1.5 s stall"
    );
    // it resumed: clean frames published after the stall's losses
    let resumed = m
        .idx
        .iter()
        .filter(|&&i| r.sent[first..i].iter().any(|x| x.line_dropped))
        .count();
    ensure!(resumed > 1000, "only {resumed} samples after the stall");
    let got = check_counts_exact(&r, &m, 10_000 / rate)?;
    eprintln!(
        "stalled host: {} published, {} lost, {on_line} of them on the line, {resumed} \
         published after it; driver: {} bytes skipped, {} bad checksums, {} bad headers",
        r.samples.len(),
        m.lost,
        got[0],
        got[1],
        got[2]
    );
    Ok(())
}

#[test]
fn floods_of_garbage_and_false_preambles_lose_nothing() -> Result<()> {
    let rate = 200;
    let r = run(
        22,
        &[
            "--false-preamble-rate",
            "0.3",
            "--garbage-rate",
            "0.5",
            "--garbage-max",
            "1024",
            "--split-writes",
        ],
        rate,
        12.0,
    )?;
    // the device as the driver learnt it in the handshake, on mti/imu0/device
    let info = r
        .device_info
        .as_ref()
        .context("no device information published")?;
    for (key, want) in [
        ("device_id", "01600A3F"),
        ("product_code", "MTi-10-2A5G4"),
        ("firmware", "1.8.2"),
        ("source", "serial"),
        ("baud", "921600"),
        ("rate_hz", "200"),
    ] {
        ensure!(
            info.get(key).map(String::as_str) == Some(want),
            "device information {key}: {info:?}"
        );
    }
    let m = check_matrix(&r)?;
    ensure!(m.lost == 0, "{} frames lost to garbage", m.lost);
    ensure!(
        r.samples.len() > 1800,
        "only {} samples at {rate} Hz:\n{}",
        r.samples.len(),
        r.driver_log
    );
    ensure!(m.garbage_floods > 800, "only {} floods", m.garbage_floods);
    ensure!(m.false_preambles > 400, "only {}", m.false_preambles);
    let got = check_counts_exact(&r, &m, 10_000 / rate)?;
    ensure!(
        got[1] > 200 && got[2] > 50,
        "few bad checksums or headers: {got:?}"
    );
    eprintln!(
        "floods: {} published, none lost; {} floods, {} false preambles; driver: {} bytes \
         skipped, {} bad checksums, {} bad headers",
        r.samples.len(),
        m.garbage_floods,
        m.false_preambles,
        got[0],
        got[1],
        got[2]
    );
    Ok(())
}

#[test]
fn an_unplug_loop_with_line_faults_loses_only_what_the_log_explains() -> Result<()> {
    let rate = 400;
    let (after_s, every_s, for_s) = (4.0, 5.0, 1.0);
    let r = run(
        23,
        &[
            "--corrupt-rate",
            "0.01",
            "--drop-rate",
            "0.01",
            "--drop-bytes-rate",
            "0.01",
            "--false-preamble-rate",
            "0.05",
            "--garbage-rate",
            "0.05",
            "--split-writes",
            "--unplug-after",
            &after_s.to_string(),
            "--unplug-every",
            &every_s.to_string(),
            "--unplug-for",
            &for_s.to_string(),
        ],
        rate,
        18.0,
    )?;
    let m = check_matrix(&r)?;
    let (first, last) = (m.idx[0], m.idx[m.idx.len() - 1]);
    let span = &r.sent[first..=last];
    // Each outage: a run of unplugged frames, one PacketCounter gap, one reconnect.
    let mut outages = Vec::new();
    let mut i = 0;
    while i < span.len() {
        if span[i].unplugged {
            let j = (i..span.len())
                .find(|&j| !span[j].unplugged)
                .unwrap_or(span.len());
            outages.push((i, j));
            i = j;
        } else {
            i += 1;
        }
    }
    ensure!(
        outages.len() == 3,
        "{} outages within the published span (unplugs at {after_s} s, then every {every_s} \
         s, for {for_s} s, over 18 s)",
        outages.len()
    );
    let reconnects = r.stats.reconnects;
    ensure!(
        reconnects == outages.len() as u64,
        "driver reconnects {reconnects} vs {} outages",
        outages.len()
    );
    let unplugs = r.emulator.unplugs;
    ensure!(unplugs >= outages.len() as u64, "{unplugs} unplugs");
    ensure!(
        r.emulator.unread_at_unplug == 0,
        "the driver left bytes unread at an unplug:\n{}",
        r.emulator_log
    );
    let published: BTreeSet<usize> = m.idx.iter().map(|i| i - first).collect();
    for &(a, b) in &outages {
        // the frame before and the one after the run were published: one gap each
        let before = (0..a).rev().find(|k| published.contains(k));
        let resumed = (b..span.len()).find(|k| published.contains(k));
        let (Some(before), Some(resumed)) = (before, resumed) else {
            bail!("an outage at the edge of the span");
        };
        ensure!(
            (before + 1..resumed).all(|k| !span[k].clean()),
            "a clean frame inside an outage"
        );
        let out_s = (span[resumed].t_ns - span[a].t_ns) as f64 / 1e9;
        ensure!(
            out_s < for_s + 2.5,
            "publishing resumed {out_s:.2} s after the unplug"
        );
        eprintln!(
            "outage: {} frames unplugged, {} frames not published, resumed {out_s:.2} s after \
             the unplug",
            b - a,
            resumed - before - 1
        );
    }
    // The decoder counted at least what was written on the frames that got through.
    let through: Vec<Sent> = span
        .iter()
        .filter(|x| !x.unplugged && !x.line_dropped)
        .copied()
        .collect();
    let lo = sum(&through);
    let got = driver_counts(&r);
    for (k, name) in ["bytes_skipped", "bad_checksums", "bad_headers"]
        .iter()
        .enumerate()
    {
        ensure!(
            got[k] >= lo[k],
            "driver {name} {} < {} written on the frames that got through",
            got[k],
            lo[k]
        );
    }
    ensure!(lo[0] > 0 && lo[1] > 0, "no junk written: {lo:?}");
    ensure!(m.corrupted > 10 && m.byte_dropped > 10 && m.false_preambles > 50);
    eprintln!(
        "unplug loop: {} published, {} lost ({} in {} outages), {reconnects} reconnects; \
         driver: {} bytes skipped (≥ {}), {} bad checksums (≥ {})",
        r.samples.len(),
        m.lost,
        outages.iter().map(|(a, b)| b - a).sum::<usize>(),
        outages.len(),
        got[0],
        lo[0],
        got[1],
        lo[1]
    );
    Ok(())
}
