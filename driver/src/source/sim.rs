//! The simulator as a real-time source: one sample per period on the host clock, the device
//! clock running `clock_drift_ppm` fast, stamps mapped from SampleTimeFine as for a device.

use super::clock::{ClockMapper, Unwrapper};
use super::{Source, SourceSample};
use crate::sim::{SimConfig, SimSample, Simulator};
use mti_recording::ImuTruth;
use mti_schemas::RawImuSample;
use mti_schemas::flags::present;
use mti_schemas::time::monotonic_ns;
use std::sync::atomic::{AtomicBool, Ordering};

/// The `present` bits the simulator fills.
pub const SIM_PRESENT: u32 = present::ACC
    | present::GYR
    | present::MAG
    | present::TEMPERATURE
    | present::STATUS_WORD
    | present::PACKET_COUNTER
    | present::SAMPLE_TIME_FINE;

/// The truth of `s` as recorded on the `truth` channel, for the sample stamped `stamp_ns`
/// (`seq` and `session` are the recorder's to set).
pub fn truth_record(s: &SimSample, stamp_ns: u64) -> ImuTruth {
    let t = &s.truth;
    ImuTruth {
        seq: 0,
        session: 0,
        stamp_ns,
        t_s: s.t_s,
        gyr: t.gyr,
        acc: t.acc,
        mag: t.mag,
        quat: t.quat,
        temperature: t.temperature,
        turn_on_bias: s.turn_on_bias,
    }
}

/// The simulated MTi-10, paced in real time.
pub struct SimSource {
    sim: Simulator,
    start_ns: u64,
    period_ns: f64,
    index: u64,
    stf: Unwrapper<32>,
    counter: Unwrapper<16>,
    clock: ClockMapper,
}

impl SimSource {
    /// Starts the simulator now; its device clock runs `drift_ppm` fast.
    pub fn new(config: &SimConfig, drift_ppm: f64) -> Self {
        Self {
            sim: Simulator::new(config),
            start_ns: monotonic_ns(),
            period_ns: 1e9 / config.rate_hz / (1.0 + drift_ppm * 1e-6),
            index: 0,
            stf: Unwrapper::default(),
            counter: Unwrapper::default(),
            clock: ClockMapper::new(),
        }
    }

    /// Converts a simulator sample as the driver would a device frame that arrived at
    /// `recv_ns`.
    pub fn to_raw(&mut self, s: &SimSample, recv_ns: u64) -> RawImuSample {
        let ticks = self.stf.unwrap(u64::from(s.sample_time_fine));
        let counter = self.counter.unwrap(u64::from(s.packet_counter));
        RawImuSample {
            packet_counter: counter,
            sample_time_fine: ticks,
            stamp_ns: self.clock.map(ticks * 100_000, recv_ns),
            recv_ns,
            present: SIM_PRESENT,
            status_word: s.status_word,
            acc: s.acc,
            gyr: s.gyr,
            mag: s.mag,
            temperature: s.temperature,
            ..Default::default()
        }
    }
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC`, waking every 50 ms to check `stop`.
/// Returns false if stopped.
pub fn sleep_until(deadline_ns: u64, stop: &AtomicBool) -> bool {
    loop {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = monotonic_ns();
        if now >= deadline_ns {
            return true;
        }
        let target = deadline_ns.min(now + 50_000_000);
        let ts = libc::timespec {
            tv_sec: (target / 1_000_000_000) as libc::time_t,
            tv_nsec: (target % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: clock_nanosleep reads the valid `ts`; the remainder pointer may be null
        // with TIMER_ABSTIME.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            );
        }
    }
}

impl Source for SimSource {
    fn metadata(&self) -> std::collections::BTreeMap<String, String> {
        std::collections::BTreeMap::from([
            ("device_id".to_owned(), "simulated".to_owned()),
            ("product_code".to_owned(), "MTi-10 (simulated)".to_owned()),
        ])
    }

    fn next_sample(
        &mut self,
        stop: &AtomicBool,
    ) -> Result<Option<SourceSample>, super::SourceError> {
        let due = self.start_ns + (self.index as f64 * self.period_ns) as u64;
        if !sleep_until(due, stop) {
            return Ok(None);
        }
        self.index += 1;
        let s = self.sim.next_sample();
        let raw = self.to_raw(&s, monotonic_ns());
        Ok(Some(SourceSample {
            raw,
            truth: Some(truth_record(&s, raw.stamp_ns)),
            new_session: false,
        }))
    }
}
