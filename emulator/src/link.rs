//! The line between the emulated device and the host, without I/O: a UART that sends at the
//! baud rate (10 bits per byte), optionally followed by a USB-serial converter that delivers
//! in bursts.
//!
//! The converter model is an FTDI-like chip: received bytes collect in its buffer; it sends
//! a USB packet as soon as `packet` bytes are in it (0: never for size) and, on its latency
//! timer, everything it holds. The timer runs free on the converter's own crystal (random
//! phase; a clock error `drift` makes each period last `period / (1 + drift)` of true time,
//! the same convention as the device's clock: negative is slow), so its beat against the
//! device's sample clock slides the way a real one does.
//!
//! Split writes ([`LinkModel::push_split`]): a frame's second part enters the UART a gap
//! after the first has left it, and without a converter [`LinkModel::take_due`] never hands
//! out both parts in one write, so the host reads the frame in two pieces. With a converter
//! its packets and timer decide the writes, as on a real one.

use std::collections::VecDeque;

/// USB-serial converter settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Burst {
    /// Latency timer period, ns.
    pub period_ns: f64,
    /// Timer phase: the first tick, `CLOCK_MONOTONIC` ns.
    pub phase_ns: u64,
    /// Bytes that make a full USB packet and go at once (0: only the timer sends).
    pub packet: usize,
    /// The converter's clock error, relative: positive runs fast, negative slow (e.g. −35e-6:
    /// each timer period lasts 35 ppm longer than `period_ns` of true time).
    pub drift: f64,
}

/// The UART plus optional converter.
#[derive(Debug, Clone)]
pub struct LinkModel {
    byte_ns: f64,
    uart_free_ns: u64,
    /// Bytes in flight: when their last byte leaves the UART (ns), the bytes, and for the
    /// second part of a split write the gap (ns) it keeps after the write before it.
    queue: VecDeque<(u64, Vec<u8>, u64)>,
    burst: Option<Burst>,
    tick: u64,
    buffer: Vec<u8>,
}

impl LinkModel {
    /// A line at `baud` (Bd), bursts as given.
    pub fn new(baud: u32, burst: Option<Burst>) -> Self {
        Self {
            byte_ns: 10.0e9 / f64::from(baud.max(1)),
            uart_free_ns: 0,
            queue: VecDeque::new(),
            burst,
            tick: 0,
            buffer: Vec::new(),
        }
    }

    /// Changes the line rate (Bd) for bytes pushed from now on.
    pub fn set_baud(&mut self, baud: u32) {
        self.byte_ns = 10.0e9 / f64::from(baud.max(1));
    }

    /// Drops everything in flight (the cable was pulled).
    pub fn clear(&mut self) {
        self.queue.clear();
        self.buffer.clear();
    }

    /// Queues `bytes` for sending from `at_ns` on (after what is already in the UART); returns
    /// when the last byte leaves the UART, ns.
    pub fn push(&mut self, at_ns: u64, bytes: Vec<u8>) -> u64 {
        self.push_with_gap(at_ns, bytes, 0)
    }

    fn push_with_gap(&mut self, at_ns: u64, bytes: Vec<u8>, gap_ns: u64) -> u64 {
        let start = at_ns.max(self.uart_free_ns);
        let done = start + (bytes.len() as f64 * self.byte_ns) as u64;
        self.uart_free_ns = done;
        self.queue.push_back((done, bytes, gap_ns));
        done
    }

    /// Queues `first`, then `second` starting `gap_ns` after the last byte of `first` left
    /// the UART; without a converter the two are delivered in separate writes at least
    /// `gap_ns` apart. Returns when the last byte leaves the UART, ns.
    pub fn push_split(&mut self, at_ns: u64, first: Vec<u8>, second: Vec<u8>, gap_ns: u64) -> u64 {
        let done = self.push(at_ns, first);
        self.push_with_gap(done + gap_ns, second, gap_ns.max(1))
    }

    fn tick_ns(b: &Burst, tick: u64) -> u64 {
        b.phase_ns + (tick as f64 * b.period_ns / (1.0 + b.drift)) as u64
    }

    /// The next instant (ns) at which [`take_due`](Self::take_due) may deliver something.
    pub fn next_due(&self) -> Option<u64> {
        let front = self.queue.front().map(|(t, _, _)| *t);
        match &self.burst {
            None => front,
            Some(b) => {
                let timer = (!self.buffer.is_empty() || front.is_some())
                    .then(|| Self::tick_ns(b, self.tick));
                match (front, timer) {
                    (Some(f), Some(t)) => Some(f.min(t)),
                    (f, t) => f.or(t),
                }
            }
        }
    }

    /// The bytes the host receives at `now_ns`, as one write. Without a converter a write
    /// ends before the second part of a split write, which is then held until its gap after
    /// `now_ns` has passed.
    pub fn take_due(&mut self, now_ns: u64) -> Vec<u8> {
        let mut out = Vec::new();
        let Some(b) = self.burst else {
            while let Some((t, _, gap)) = self.queue.front_mut()
                && *t <= now_ns
            {
                if *gap > 0 && !out.is_empty() {
                    *t = (*t).max(now_ns + *gap);
                    break;
                }
                if let Some((_, bytes, _)) = self.queue.pop_front() {
                    out.extend_from_slice(&bytes);
                }
            }
            return out;
        };
        // Replay converter events in time order up to now: arrivals and timer ticks.
        loop {
            let arrival = self
                .queue
                .front()
                .map(|(t, _, _)| *t)
                .filter(|t| *t <= now_ns);
            let tick = Self::tick_ns(&b, self.tick);
            match arrival {
                Some(a) if a < tick || tick > now_ns => {
                    if let Some((_, bytes, _)) = self.queue.pop_front() {
                        self.buffer.extend_from_slice(&bytes);
                    }
                    if b.packet > 0 && self.buffer.len() >= b.packet {
                        let n = self.buffer.len() / b.packet * b.packet;
                        out.extend(self.buffer.drain(..n));
                    }
                }
                _ if tick <= now_ns => {
                    out.append(&mut self.buffer);
                    self.tick += 1;
                }
                _ => break,
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uart_paces_bytes_and_converter_bursts() {
        let mut l = LinkModel::new(1_000_000, None); // 10 µs per byte
        assert_eq!(l.push(1_000, vec![0; 10]), 101_000);
        assert_eq!(l.push(50_000, vec![1; 10]), 201_000);
        assert_eq!(l.next_due(), Some(101_000));
        assert_eq!(l.take_due(150_000).len(), 10);
        assert_eq!(l.take_due(201_000).len(), 10);

        let burst = Burst {
            period_ns: 16e6,
            phase_ns: 5_000_000,
            packet: 0,
            drift: 0.0,
        };
        let mut l = LinkModel::new(1_000_000, Some(burst));
        l.push(0, vec![0; 10]);
        l.push(10_000_000, vec![1; 10]);
        assert!(l.take_due(4_999_999).is_empty());
        assert_eq!(l.take_due(5_000_000).len(), 10); // first tick at 5 ms
        assert!(l.take_due(20_000_000).is_empty()); // second frame waits for 21 ms
        assert_eq!(l.next_due(), Some(21_000_000));
        assert_eq!(l.take_due(21_000_000), vec![1; 10]);

        let mut l = LinkModel::new(1_000_000, Some(Burst { packet: 8, ..burst }));
        l.push(0, vec![7; 10]);
        assert_eq!(l.take_due(100_000).len(), 8); // a full packet goes at once
        assert_eq!(l.take_due(5_000_000).len(), 2); // the rest on the timer

        // A converter clock 1000 ppm slow: its ticks come 1000 ppm late (16.016 ms apart).
        let slow = Burst {
            drift: -1e-3,
            ..burst
        };
        let t = |k| LinkModel::tick_ns(&slow, k);
        assert!(
            (t(1000) - t(0)).abs_diff(16_016_016_016) < 2,
            "{}",
            t(1000) - t(0)
        );
    }

    #[test]
    fn split_parts_go_in_separate_writes() {
        let mut l = LinkModel::new(1_000_000, None); // 10 µs per byte
        // part 1 leaves at 30 µs, part 2 starts 200 µs later and leaves at 250 µs
        assert_eq!(l.push_split(0, vec![1; 3], vec![2; 2], 200_000), 250_000);
        l.push(0, vec![3; 1]); // behind part 2: 260 µs
        assert_eq!(l.take_due(30_000), vec![1; 3]);
        assert!(l.take_due(100_000).is_empty());
        // a late wake-up: everything is due, but part 2 waits its gap after part 1's write
        let mut m = l.clone();
        assert_eq!(l.take_due(250_000), vec![2, 2]);
        assert_eq!(l.take_due(260_000), vec![3]);
        let mut late = LinkModel::new(1_000_000, None);
        late.push_split(0, vec![1; 3], vec![2; 2], 200_000);
        assert_eq!(late.take_due(1_000_000), vec![1; 3]);
        assert_eq!(late.next_due(), Some(1_200_000));
        assert!(late.take_due(1_100_000).is_empty());
        assert_eq!(late.take_due(1_200_000), vec![2, 2]);
        m.clear();
        assert_eq!(m.next_due(), None);
    }
}
