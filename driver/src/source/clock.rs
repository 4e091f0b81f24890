//! Device time to host time: unwraps SampleTimeFine (u32, 10 kHz) and PacketCounter (u16), and
//! maps device instants onto `CLOCK_MONOTONIC` with an estimator of offset and drift that only
//! moves forward.
//!
//! Host arrival times are the device instants plus a delay that is never negative (transport,
//! USB-serial buffering, scheduling). The estimator works on the lower envelope of the
//! residual `arrival − device`: within each 1 s window it keeps the smallest residual and
//! remembers the last [`MEMORY`] window minima (320 s). The mapped stamp is
//! `device + line(device)`, never later than the arrival and never before the previous stamp.
//! The line is refitted once per window (O(`MEMORY`), no allocation).
//!
//! The converter's sawtooth: a USB-serial converter (FTDI) sends a 62-byte USB packet as soon
//! as it is full and whatever it holds at each tick of its latency timer (16 ms). The timer
//! runs on the converter's crystal and beats against the sample clock, so the smallest delay
//! in a window sweeps linearly across `gcd(timer, sample period)` (2 ms at 100 Hz, 0.5 ms at
//! 400 Hz, 1 ms at 1000 Hz) and jumps back once per beat period, `gcd / relative drift`
//! (36 s, 9 s and 18 s at 55 ppm). The window minima are a sawtooth: straight branches
//! separated by jumps; only the low end of each branch, its bottom, is tight (on the clock
//! line plus the smallest host latency). At 100 Hz that is one window in 36, and one late
//! wake-up there spoils it.
//!
//! The fit (`fit_bottoms`): split the minima into branches at the jumps (a change from one
//! window to the next of over `STEP_NS` more than the branches' typical slope; a lone
//! window off the branch, or a one-window branch between two others, is a stall, a late
//! wake-up or a stray tight sample, and is skipped). At each jump the lower side is a bottom.
//! Its value is the window's minimum lowered onto its branch's lower envelope: the branches'
//! common slope (the median slope between windows half a branch apart) through the lowest
//! of its windows within `NEAR_END_NS` of the bottom, so a bottom rests on a dozen
//! or more windows of a hundred samples or more rather than on the few samples near it (at
//! most `REFINE_MAX_NS` lower). Bottoms whose jump goes the other way or differs from the
//! median jump by over `STEP_TOL` are dropped. The line's slope is the median of the slopes
//! between pairs of the recent bottoms (Theil–Sen; the last `BOTTOM_SPAN_NS`, at least
//! `MIN_BOTTOMS`, spanning at least `MIN_SPAN_NS`), its level the lowest bottom that
//! another one confirms, then lowered under every window minimum from the first bottom on
//! (those are hard bounds).
//!
//! Without a clean sawtooth the line rests on the lower convex hull of the last
//! `HULL_MEMORY` minima, or the last `DENSE_MEMORY` when most of those are tight
//! (`fit_dense_or_hull`). Not clean: no converter (every window tight); converter data whose
//! windows mostly hold a tight sample (the end of a frame that filled a USB packet: an FTDI
//! chip packs bytes as they come); fewer than two bottoms or too short a span; jumps under
//! 0.3 ms; a quarter of the jumps not the sawtooth's; bottoms that do not lie on one line; or
//! minima that do not fill the sawtooth's height.
//!
//! Settling: with a converter, the line is right once the bottoms span `MIN_SPAN_NS` (two
//! bottoms at 100 Hz, three or four at 400 and 1000 Hz): two beat periods plus 10 s after the
//! start, at least 60 s (83 s at 100 Hz, 60 s at 400 and 1000 Hz with a 16 ms timer and
//! 55 ppm). It is firm once three bottoms span that (three beat periods plus 10 s, at least
//! 60 s: 118 s at 100 Hz): the median of three slopes is not tilted by one bottom that a late
//! host spoiled, while two bottoms are; each further bottom makes it firmer. Drift changes (a warm-up of 2 ppm over 100 s) are followed within
//! the bottoms' span (unit test). A beat period longer than a third of `HULL_MEMORY` while
//! fewer than two bottoms are in memory leaves the error up to `gcd`.

/// Unwraps a wrapping counter of `BITS` bits into a u64 that keeps counting.
#[derive(Debug, Clone, Copy, Default)]
pub struct Unwrapper<const BITS: u32> {
    last: Option<u64>,
    high: u64,
}

impl<const BITS: u32> Unwrapper<BITS> {
    const MODULUS: u64 = 1 << BITS;

    /// The unwrapped value of the next reading (readings must come in order, less than half
    /// the counter's range apart).
    pub fn unwrap(&mut self, value: u64) -> u64 {
        let value = value & (Self::MODULUS - 1);
        if let Some(last) = self.last
            && value < last
            && last - value > Self::MODULUS / 2
        {
            self.high += Self::MODULUS;
        }
        self.last = Some(value);
        self.high + value
    }

    /// Forgets the history (after a device restart).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// Length of one envelope window, ns of device time.
const WINDOW_NS: f64 = 1.0e9;
/// Window minima the fit remembers (windows of 1 s of device time, so 320 s).
pub const MEMORY: usize = 320;
/// Window minima the hull fit (no sawtooth) rests on, the most recent: 192 s, so that each
/// third holds a tight minimum for beat periods up to 64 s.
const HULL_MEMORY: usize = 192;
/// Window minima the hull fit rests on when most are tight (no converter, say): 96 s, short
/// enough to follow a warm-up's drift change.
const DENSE_MEMORY: usize = 96;
/// How close to the hull line a tight window minimum lies, ns.
const DENSE_NS: f64 = 50_000.0;
/// Largest change of the window minimum from one window to the next beyond the branches'
/// typical slope, ns: more than the scatter of window minima under load (tens of µs), less
/// than the sawtooth's jump (`gcd(timer, sample period)`: 0.5–2 ms with a 16 ms timer). A
/// larger change is a jump between branches or, if the window after it is back on the branch,
/// a stall or a stray tight sample (skipped).
const STEP_NS: f64 = 150_000.0;
/// How far from its tight end a branch's line looks, ns of device time.
const NEAR_END_NS: f64 = 24.0e9;
/// How far a bottom's jump may differ from the median jump, relative.
const STEP_TOL: f64 = 0.25;
/// Windows a branch needs for its own line (to refine its tight end).
const MIN_BRANCH: usize = 4;
/// Windows of the typical branch for the minima to be a clean sawtooth whose branches'
/// lines may refine its bottoms (shorter: tight samples come often and irregularly).
const CLEAN_BRANCH: usize = 8;
/// The most a branch's line may lower its tight end below that window's minimum, ns: about the
/// scheduling delay a whole window of samples near a bottom can share under load.
const REFINE_MAX_NS: f64 = 60_000.0;
/// Most bottoms (tight ends of branches) the line rests on, the most recent ones.
const BOTTOMS: usize = 40;
/// The line rests on the bottoms of the last [`BOTTOM_SPAN_NS`], but on at least this many.
const MIN_BOTTOMS: usize = 4;
/// How far back the line's bottoms go once it has [`MIN_BOTTOMS`], ns of device time.
const BOTTOM_SPAN_NS: f64 = 96.0e9;
/// How close above the lowest bottom (at the line's slope) another must be to confirm it, ns.
const CONFIRM_NS: f64 = 25_000.0;
/// How close above the lowest bottom (at the line's slope) more than half of them must lie
/// for the sawtooth to be clean, ns.
const FIT_NS: f64 = 50_000.0;
/// The shortest time between the first and the last bottom used, ns.
const MIN_SPAN_NS: f64 = 25.0e9;

/// Maps device time to host time.
#[derive(Debug, Clone)]
pub struct ClockMapper {
    /// First (device, host) pair, ns: everything else is relative to it (small f64 values).
    origin: Option<(f64, f64)>,
    /// Start of the open window, device ns since the origin.
    window_start: f64,
    /// Smallest residual of the open window: (device ns, residual ns).
    window_min: (f64, f64),
    /// Ring of the closed windows' minima, oldest overwritten first.
    minima: [(f64, f64); MEMORY],
    /// Windows closed so far.
    count: usize,
    /// Smallest residual so far (the line until two windows closed), ns.
    running_min: f64,
    /// Drift: residual ns per device ns.
    slope: f64,
    /// Residual at device time 0 (the origin), ns.
    intercept: f64,
    /// Bottoms the last fit rested on (0: it fell back to the hull of the minima).
    bottoms: usize,
    last_stamp: u64,
}

impl Default for ClockMapper {
    fn default() -> Self {
        Self {
            origin: None,
            window_start: 0.0,
            window_min: (0.0, f64::INFINITY),
            minima: [(0.0, 0.0); MEMORY],
            count: 0,
            running_min: f64::INFINITY,
            slope: 0.0,
            intercept: 0.0,
            bottoms: 0,
            last_stamp: 0,
        }
    }
}

impl ClockMapper {
    /// A mapper with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// The current drift estimate: host ns per device ns, minus 1.
    pub fn drift(&self) -> f64 {
        self.slope
    }

    /// How many sawtooth bottoms (see the module doc) the current line rests on: 0 while it
    /// rests on the hull of the window minima (no converter, or fewer than two bottoms seen).
    pub fn bottoms(&self) -> usize {
        self.bottoms
    }

    /// Forgets the history (after a device restart or a long outage).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The host instant (`CLOCK_MONOTONIC` ns) of a sample stamped `device_ns` on the device
    /// that arrived at `arrival_ns`. No allocation; a fit (O([`MEMORY`])) once per window.
    pub fn map(&mut self, device_ns: u64, arrival_ns: u64) -> u64 {
        let (dev0, host0) = *self
            .origin
            .get_or_insert((device_ns as f64, arrival_ns as f64));
        let d = device_ns as f64 - dev0;
        // Arrival delay plus clock offset and drift: its lower envelope is the clock line.
        let r = arrival_ns as f64 - host0 - d;
        if r < self.window_min.1 {
            self.window_min = (d, r);
        }
        if r < self.running_min {
            self.running_min = r;
        }
        if d - self.window_start >= WINDOW_NS {
            if self.window_min.1.is_finite() {
                self.minima[self.count % MEMORY] = self.window_min;
                self.count += 1;
                self.fit();
            }
            self.window_start = d;
            self.window_min = (d, f64::INFINITY);
        }
        let line = if self.count >= 2 {
            self.intercept + self.slope * d
        } else {
            self.running_min
        };
        let stamp = host0 + d + line;
        let stamp = if stamp.is_finite() && stamp > 0.0 {
            stamp as u64
        } else {
            arrival_ns
        };
        let stamp = stamp.min(arrival_ns).max(self.last_stamp.saturating_add(1));
        self.last_stamp = stamp;
        stamp
    }

    /// Rests the line on the remembered window minima: on the sawtooth's bottoms if two or
    /// more are in the memory, else on their lower hull (see the module doc).
    fn fit(&mut self) {
        let n = self.count.min(MEMORY);
        if n < 2 {
            return;
        }
        // The ring in time order.
        let mut pts = [(0.0, 0.0); MEMORY];
        let oldest = self.count - n;
        for (i, p) in pts[..n].iter_mut().enumerate() {
            *p = self.minima[(oldest + i) % MEMORY];
        }
        let pts = &pts[..n];
        // Tight minima that come often make the hull line right; else the sawtooth's bottoms.
        let (hull, dense) = fit_dense_or_hull(pts);
        let (line, bottoms) = match (dense, fit_bottoms(pts)) {
            (false, Some((line, k))) => (Some(line), k),
            _ => (hull, 0),
        };
        if let Some((slope, intercept)) = line
            && slope.is_finite()
            && intercept.is_finite()
        {
            self.slope = slope;
            self.intercept = intercept;
            self.bottoms = bottoms;
        }
    }
}

/// Lower convex hull of points sorted by x (Andrew's monotone chain) into `hull`; returns the
/// number of vertices.
fn lower_hull(pts: impl Iterator<Item = (f64, f64)>, hull: &mut [(f64, f64)]) -> usize {
    let mut h = 0;
    for p in pts {
        while h >= 2 {
            let (a, b) = (hull[h - 2], hull[h - 1]);
            let cross = (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0);
            if cross <= 0.0 {
                h -= 1;
            } else {
                break;
            }
        }
        if h < hull.len() {
            hull[h] = p;
            h += 1;
        }
    }
    h
}

/// The hull line ([`fit_hull`]) of the last [`HULL_MEMORY`] minima, or of the last
/// [`DENSE_MEMORY`] if most of those lie within [`DENSE_NS`] of it (tight minima come often:
/// a shorter memory follows a drift change sooner); and whether they do.
fn fit_dense_or_hull(pts: &[(f64, f64)]) -> (Option<(f64, f64)>, bool) {
    let n = pts.len();
    let Some((slope, intercept)) = fit_hull(&pts[n.saturating_sub(HULL_MEMORY)..]) else {
        return (None, false);
    };
    let recent = &pts[n.saturating_sub(DENSE_MEMORY)..];
    let near = recent
        .iter()
        .filter(|v| v.1 - slope * v.0 - intercept <= DENSE_NS)
        .count();
    let dense = 2 * near > recent.len();
    if n > DENSE_MEMORY && dense {
        (fit_hull(recent).or(Some((slope, intercept))), true)
    } else {
        (Some((slope, intercept)), dense)
    }
}

/// The line on the lower hull of all minima: slope from the chord between the last hull
/// vertex in the memory's first third and the first one in its last third, intercept from the
/// lowest minimum at that slope from the chord's start on. Right whenever every window (or
/// each third) holds a tight minimum: without a converter, and the fallback with one.
fn fit_hull(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = pts.len();
    let mut hull = [(0.0, 0.0); MEMORY];
    let h = lower_hull(pts.iter().copied(), &mut hull);
    let hull = &hull[..h];
    let (x0, x1) = (pts.first()?.0, pts.last()?.0);
    let span = x1 - x0;
    if n < 2 || span <= 0.0 {
        return None;
    }
    let p = *hull.iter().rev().find(|v| v.0 <= x0 + span / 3.0)?;
    let q = *hull.iter().find(|v| v.0 >= x1 - span / 3.0 && v.0 > p.0)?;
    let slope = (q.1 - p.1) / (q.0 - p.0);
    let intercept = pts
        .iter()
        .filter(|v| v.0 >= p.0)
        .map(|v| v.1 - slope * v.0)
        .fold(f64::INFINITY, f64::min);
    Some((slope, intercept))
}

/// One bottom of the sawtooth: where a branch's tight end meets the jump to the next branch
/// (see the module doc).
#[derive(Debug, Clone, Copy, Default)]
struct Bottom {
    /// Device ns.
    x: f64,
    /// Residual ns: the window minimum there, lowered onto its branch's line.
    y: f64,
    /// Height of the jump, ns (positive: the sawtooth falls towards its bottoms).
    step: f64,
}

/// The line (slope, intercept) through the sawtooth's bottoms and the number of bottoms it
/// used, if the minima `pts` (time order) are a clean sawtooth holding at least two
/// consistent bottoms at least [`MIN_SPAN_NS`] apart; the steps are in the module doc.
fn fit_bottoms(pts: &[(f64, f64)]) -> Option<((f64, f64), usize)> {
    let n = pts.len();
    // The typical change from one window to the next (the branches' slope, roughly), ns per
    // ns.
    let mut rises = [0.0; MEMORY];
    for (r, w) in rises.iter_mut().zip(pts.windows(2)) {
        *r = (w[1].1 - w[0].1) / (w[1].0 - w[0].0).max(1.0);
    }
    let rises = &mut rises[..n - 1];
    rises.sort_unstable_by(f64::total_cmp);
    let coarse = rises.get(rises.len() / 2).copied().unwrap_or(0.0);
    let near = |a: (f64, f64), b: (f64, f64)| {
        (b.1 - a.1 - coarse * (b.0 - a.0)).abs() <= STEP_NS * ((b.0 - a.0) / WINDOW_NS).max(1.0)
    };
    // Branch of each point (usize::MAX: a skipped stall); branches are numbered in time.
    let mut branch = [usize::MAX; MEMORY];
    branch[0] = 0;
    let mut branches = 1;
    // The last point of the current branch, its length, and the last point of the branch
    // before it.
    let (mut prev, mut run, mut earlier) = (0, 1, usize::MAX);
    for i in 1..n {
        if near(pts[prev], pts[i]) {
            branch[i] = branches - 1;
            (prev, run) = (i, run + 1);
            continue;
        }
        if i + 1 < n && near(pts[prev], pts[i + 1]) {
            // off the branch for one window only: a stall, or one tight sample between two
            // bottoms (a timer tick split a frame so that its end filled a USB packet)
            continue;
        }
        if run == 1 && earlier != usize::MAX {
            // a branch of one window between two others (a late wake-up on the first window
            // after a jump, say): skip it, and go on from the branch before it
            branch[prev] = usize::MAX;
            branches -= 1;
            (prev, run, earlier) = (earlier, 2, usize::MAX);
            if near(pts[prev], pts[i]) {
                branch[i] = branches - 1;
                (prev, run) = (i, run + 1);
                continue;
            }
        }
        branch[i] = branches;
        branches += 1;
        (prev, run, earlier) = (i, 1, prev);
    }
    if branches < 2 {
        return None;
    }
    // Per branch: first and last point, and point count.
    let mut first = [0usize; MEMORY];
    let mut last = [0usize; MEMORY];
    let mut len = [0usize; MEMORY];
    for (i, &b) in branch[..n].iter().enumerate() {
        if b == usize::MAX {
            continue;
        }
        if len[b] == 0 {
            first[b] = i;
        }
        last[b] = i;
        len[b] += 1;
    }
    // The typical branch: the length of the branch the median window is on.
    let mut lens = [0usize; MEMORY];
    let mut w = 0;
    for &b in branch[..n].iter().filter(|&&b| b != usize::MAX) {
        lens[w] = len[b];
        w += 1;
    }
    lens[..w].sort_unstable();
    let typical = lens[w / 2];
    // The branches' slope, finer: the median slope between windows half a branch apart.
    let mut slopes = [0.0; MEMORY];
    let mut m = 0;
    let mut members = [0usize; MEMORY];
    for b in 0..branches {
        if len[b] < MIN_BRANCH {
            continue;
        }
        let mut k = 0;
        for i in (first[b]..=last[b]).filter(|&i| branch[i] == b) {
            members[k] = i;
            k += 1;
        }
        let lag = k / 2;
        for j in 0..k - lag {
            let (p, q) = (pts[members[j]], pts[members[j + lag]]);
            if m < MEMORY && q.0 > p.0 {
                slopes[m] = (q.1 - p.1) / (q.0 - p.0);
                m += 1;
            }
        }
    }
    let rise = if m > 0 {
        let slopes = &mut slopes[..m];
        slopes.sort_unstable_by(f64::total_cmp);
        slopes[m / 2]
    } else {
        coarse
    };
    // The lower-envelope line of branch `b` (slope `rise`, through its lowest window) over its
    // windows within [`NEAR_END_NS`] of its start (`at_start`) or of its end; none for a
    // short branch, or when the minima are no clean sawtooth.
    let line_of = |b: usize, at_start: bool| -> Option<(f64, f64)> {
        if typical < CLEAN_BRANCH || len[b] < MIN_BRANCH {
            return None;
        }
        let (x0, x1) = (pts[first[b]].0, pts[last[b]].0);
        let (x0, x1) = if at_start {
            (x0, x1.min(x0 + NEAR_END_NS))
        } else {
            (x0.max(x1 - NEAR_END_NS), x1)
        };
        let offsets = || {
            (first[b]..=last[b])
                .filter(move |&i| branch[i] == b && pts[i].0 >= x0 && pts[i].0 <= x1)
                .map(|i| pts[i].1 - rise * pts[i].0)
        };
        let intercept = offsets().fold(f64::INFINITY, f64::min);
        (offsets().count() >= MIN_BRANCH).then_some((rise, intercept))
    };
    let mut bottoms = [Bottom::default(); MEMORY];
    let mut k = 0;
    for a in 0..branches - 1 {
        let b = a + 1;
        if len[a] < 2 || len[b] < 2 {
            continue;
        }
        let (pa, pb) = (pts[last[a]], pts[first[b]]);
        let step = pa.1 - pb.1;
        // Falls to its bottoms (a jump up follows a bottom) or rises from them.
        let (p, own) = if step > 0.0 { (pb, b) } else { (pa, a) };
        let y = match line_of(own, own == b) {
            Some((s, c)) => p.1.min((c + s * p.0).max(p.1 - REFINE_MAX_NS)),
            // In a clean sawtooth a bottom counts once its branch can refine it.
            None if typical >= CLEAN_BRANCH => continue,
            None => p.1,
        };
        bottoms[k] = Bottom { x: p.0, y, step };
        k += 1;
    }
    let found = &mut bottoms[..k];
    // The sawtooth's jumps all go one way and have one height.
    let up = found.iter().filter(|b| b.step > 0.0).count();
    let sign = if 2 * up >= k { 1.0 } else { -1.0 };
    let mut steps = [0.0; MEMORY];
    let mut m = 0;
    for b in found.iter().filter(|b| b.step * sign > 0.0) {
        steps[m] = b.step.abs();
        m += 1;
    }
    if m < 2 {
        return None;
    }
    steps[..m].sort_unstable_by(f64::total_cmp);
    let median = steps[m / 2];
    if median < 2.0 * STEP_NS {
        return None;
    }
    // In a sawtooth every jump is a bottom's: if other jumps are common, the minima are
    // irregular (tight samples at random), not a sawtooth.
    let valid =
        |b: &Bottom| b.step * sign > 0.0 && (b.step.abs() - median).abs() <= STEP_TOL * median;
    if 4 * found.iter().filter(|b| valid(b)).count() < 3 * k {
        return None;
    }
    let mut used = [(0.0, 0.0); BOTTOMS];
    let mut u = 0;
    let newest = pts[n - 1].0;
    for b in found.iter().rev() {
        if u == BOTTOMS || (u >= MIN_BOTTOMS && newest - b.x > BOTTOM_SPAN_NS) {
            break;
        }
        if valid(b) {
            used[u] = (b.x, b.y);
            u += 1;
        }
    }
    let used = &mut used[..u];
    used.reverse();
    if u < 2 || used[u - 1].0 - used[0].0 < MIN_SPAN_NS {
        return None;
    }
    // Slope: the median of the slopes between pairs of bottoms (Theil-Sen: a spoiled bottom
    // or two do not tilt it).
    let mut slopes = [0.0; BOTTOMS * (BOTTOMS - 1) / 2];
    let mut m = 0;
    for i in 0..u {
        for j in i + 1..u {
            let dx = used[j].0 - used[i].0;
            if dx >= MIN_SPAN_NS / 2.0 {
                slopes[m] = (used[j].1 - used[i].1) / dx;
                m += 1;
            }
        }
    }
    if m == 0 {
        return None;
    }
    let slopes = &mut slopes[..m];
    slopes.sort_unstable_by(f64::total_cmp);
    let slope = if m % 2 == 1 {
        slopes[m / 2]
    } else {
        (slopes[m / 2 - 1] + slopes[m / 2]) / 2.0
    };
    // Level: the lowest bottom that another one confirms (within [`CONFIRM_NS`] above it; a
    // lone low one may be a branch line gone astray), then under every window minimum from
    // the first bottom on (those are hard bounds).
    let mut offsets = [0.0; BOTTOMS];
    for (o, v) in offsets.iter_mut().zip(used.iter()) {
        *o = v.1 - slope * v.0;
    }
    let offsets = &mut offsets[..u];
    offsets.sort_unstable_by(f64::total_cmp);
    let level = offsets
        .windows(2)
        .find(|w| w[1] - w[0] <= CONFIRM_NS)
        .map_or(offsets[u / 2], |w| w[0]);
    // The bottoms lie on one line: more than half of them near the lowest.
    let close = offsets
        .iter()
        .filter(|&&o| o - offsets[0] <= FIT_NS)
        .count();
    if 2 * close <= u {
        return None;
    }
    let from = used[0].0;
    let intercept = pts
        .iter()
        .filter(|v| v.0 >= from)
        .map(|v| v.1 - slope * v.0)
        .fold(level, f64::min);
    // A sawtooth fills its height: the window minima lie evenly between the line and a jump
    // above it, so their median is near half a jump. Minima mostly near the line are tight
    // already (the few jumps are noise), and the hull fits them better.
    let mut heights = [0.0; MEMORY];
    let mut h = 0;
    for v in pts.iter().filter(|v| v.0 >= from) {
        heights[h] = v.1 - slope * v.0 - intercept;
        h += 1;
    }
    let heights = &mut heights[..h];
    heights.sort_unstable_by(f64::total_cmp);
    if heights[h / 2] < median / 4.0 {
        return None;
    }
    Some(((slope, intercept), u))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_unwrap_across_wraps() {
        let mut u = Unwrapper::<16>::default();
        let mut out = Vec::new();
        for v in [65_530u64, 65_535, 3, 10, 65_000, 2] {
            out.push(u.unwrap(v));
        }
        assert_eq!(
            out,
            vec![
                65_530,
                65_535,
                65_539,
                65_546,
                65_000 + 65_536,
                2 + 2 * 65_536
            ]
        );
        let mut t = Unwrapper::<32>::default();
        assert_eq!(t.unwrap(u32::MAX as u64), u32::MAX as u64);
        assert_eq!(t.unwrap(5), (1u64 << 32) + 5);
    }

    /// When the host reads the frame's last byte: a synthetic serial link. The device samples
    /// every `1/rate_hz` of its own clock, `device_ppm` fast, and sends a frame of
    /// [`FRAME_BYTES`] at 921600 Bd from its sample instant. With `timer_ms > 0` an FTDI-like
    /// converter collects the bytes: it sends a USB packet as soon as [`PACKET`] bytes are in
    /// it, and everything it holds at each tick of its free-running latency timer (its clock
    /// `converter_ppm` fast, first tick at `phase_ns`). The host reads each delivery after
    /// [`FLOOR_NS`] plus a latency shared by everything that read returns: a load level that
    /// wanders (uniform up to `wander_ns`, redrawn every 250 ms), an exponential tail of mean
    /// `tail_ns`, with probability `stall_p` a stall of up to `stall_ns`, and `late_tight_ns`
    /// more when the read holds a frame that ended less than 100 µs before the delivery (so
    /// every tight sample is late). A read returns every delivery made before it.
    #[derive(Debug, Clone, Copy)]
    struct Link {
        rate_hz: u32,
        device_ppm: f64,
        timer_ms: f64,
        converter_ppm: f64,
        phase_ns: f64,
        wander_ns: f64,
        tail_ns: f64,
        stall_p: f64,
        stall_ns: f64,
        late_tight_ns: f64,
        seed: u64,
    }

    /// Host time of the first sample, ns.
    const HOST0: f64 = 1.0e12;
    /// An MTData2 frame with the driver's default outputs, bytes.
    const FRAME_BYTES: usize = 76;
    /// One byte at 921600 Bd (10 bits), ns.
    const BYTE_NS: f64 = 10.0e9 / 921_600.0;
    /// A full USB packet of an FTDI chip, bytes (64 less 2 status bytes).
    const PACKET: usize = 62;
    /// The smallest host latency, ns: a bias no estimator can see from the host.
    const FLOOR_NS: f64 = 30_000.0;

    /// A uniform number in (0, 1] from `seed` and `i` (splitmix64).
    fn uniform(seed: u64, i: u64) -> f64 {
        let mut z = seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// What one run of [`Link::run`] saw.
    struct Errors {
        /// `stamp − true sample instant` in the measured span, ns.
        after: Vec<f64>,
        /// Every stamp rose, and none in the measured span was later than its arrival.
        forward: bool,
    }

    impl Link {
        /// The emulator's converter with the load of a busy 2-core machine.
        fn burst(rate_hz: u32, device_ppm: f64, converter_ppm: f64, phase_ns: f64) -> Self {
            Self {
                rate_hz,
                device_ppm,
                timer_ms: 16.0,
                converter_ppm,
                phase_ns,
                wander_ns: 40_000.0,
                tail_ns: 50_000.0,
                stall_p: 0.05,
                stall_ns: 2.0e6,
                late_tight_ns: 0.0,
                seed: 3,
            }
        }

        /// (true sample instant, host read instant) of each sample over `secs`; the device's
        /// drift is `device_ppm` plus `ramp(t_s)`, ppm.
        fn samples(&self, secs: f64, ramp: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
            let period = 1.0e9 / f64::from(self.rate_hz);
            let tick = self.timer_ms * 1.0e6 / (1.0 + self.converter_ppm * 1e-6);
            let n = (secs * f64::from(self.rate_hz)) as usize;
            let mut truth = Vec::with_capacity(n);
            let mut t = HOST0;
            for _ in 0..n {
                truth.push(t);
                t += period / (1.0 + (self.device_ppm + ramp((t - HOST0) / 1e9)) * 1e-6);
            }
            // Deliveries: (instant, frames complete at the host after it, latest frame end).
            let mut deliveries: Vec<(f64, usize, f64)> = Vec::new();
            let (mut held, mut complete, mut end, mut j, mut uart) = (0, 0, 0.0, 0u64, 0.0f64);
            let tick_at = |j: u64| HOST0 + self.phase_ns + j as f64 * tick;
            for (k, &tk) in truth.iter().enumerate() {
                let start = tk.max(uart);
                for i in 0..FRAME_BYTES {
                    let at = start + (i + 1) as f64 * BYTE_NS;
                    if self.timer_ms <= 0.0 {
                        if i + 1 == FRAME_BYTES {
                            deliveries.push((at, k + 1, at));
                        }
                        continue;
                    }
                    while tick_at(j) <= at {
                        if held > 0 {
                            deliveries.push((tick_at(j), complete, end));
                            held = 0;
                        }
                        j += 1;
                    }
                    held += 1;
                    if i + 1 == FRAME_BYTES {
                        (complete, end) = (k + 1, at);
                    }
                    if held == PACKET {
                        deliveries.push((at, complete, end));
                        held = 0;
                    }
                }
                uart = start + FRAME_BYTES as f64 * BYTE_NS;
            }
            let mut out = Vec::with_capacity(n);
            let (mut next, mut m, mut read_no) = (0, 0, 0u64);
            while m < deliveries.len() {
                let (at, _, end) = deliveries[m];
                read_no += 1;
                let u = |salt: u64| uniform(self.seed ^ salt, read_no);
                let load =
                    self.wander_ns * uniform(self.seed ^ 0x77, ((at - HOST0) / 0.25e9) as u64);
                let mut latency = FLOOR_NS + load - self.tail_ns * u(0).ln();
                if u(0x55) < self.stall_p {
                    latency += self.stall_ns * u(0xAA);
                }
                if at - end < 100_000.0 {
                    latency += self.late_tight_ns;
                }
                let read = at + latency;
                let mut upto = 0;
                while m < deliveries.len() && deliveries[m].0 <= read {
                    upto = upto.max(deliveries[m].1);
                    m += 1;
                }
                while next < upto {
                    out.push((truth[next], read));
                    next += 1;
                }
            }
            out
        }

        /// Feeds `secs` of samples through a fresh mapper as the serial source does (arrival
        /// minus wire time) and keeps the errors from `settle_s` on.
        fn run(&self, secs: f64, settle_s: f64, ramp: impl Fn(f64) -> f64) -> Errors {
            let mut m = ClockMapper::new();
            let period = 1.0e9 / f64::from(self.rate_hz);
            let wire = FRAME_BYTES as f64 * BYTE_NS;
            let (mut after, mut forward, mut last) = (Vec::new(), true, 0u64);
            for (k, (truth, read)) in self.samples(secs, ramp).into_iter().enumerate() {
                let arrival = (read - wire) as u64;
                let stamp = m.map((k as f64 * period) as u64, arrival);
                forward &= stamp > last;
                last = stamp;
                if (truth - HOST0) / 1e9 >= settle_s {
                    // Before settling a burst's frames may all be held at its arrival, and the
                    // later ones pushed past it by the forward-only rule; not once settled.
                    forward &= stamp <= arrival;
                    after.push(stamp as f64 - truth);
                }
            }
            Errors { after, forward }
        }

        /// Beat period of the converter's timer against the sample period, s.
        fn beat_s(&self) -> f64 {
            let g = gcd(
                (self.timer_ms * 1e6) as u64,
                1_000_000_000 / u64::from(self.rate_hz),
            );
            g as f64 / ((self.device_ppm - self.converter_ppm).abs() * 1e-6) / 1e9
        }
    }

    fn gcd(mut a: u64, mut b: u64) -> u64 {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    }

    /// p50, p99 and max of `|e|`, µs.
    fn spread(e: &[f64]) -> (f64, f64, f64) {
        let mut v: Vec<f64> = e.iter().map(|x| x.abs() / 1e3).collect();
        v.sort_by(f64::total_cmp);
        let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        (at(0.5), at(0.99), at(1.0))
    }

    /// The acceptance in the link model: two beat periods plus 10 s after the start, at least
    /// 60 s (83 s at 100 Hz), 60 s of stamps with p99 under 100 µs, on a loaded host: the load level
    /// wanders by 40 µs, 5 % of the reads stall up to 2 ms. Both drift directions (the
    /// sawtooth rising from its bottoms and falling to them), three timer phases, two seeds.
    #[test]
    fn bursts_under_load_settle_within_two_beats() {
        for rate in [100, 400, 1000] {
            let mut worst: f64 = 0.0;
            for converter_ppm in [-35.0, 75.0] {
                for phase in [1.0e6, 5.3e6, 11.0e6] {
                    for seed in [1, 2] {
                        let link = Link {
                            seed,
                            ..Link::burst(rate, 20.0, converter_ppm, phase)
                        };
                        let settle = (2.0 * link.beat_s() + 10.0).max(60.0);
                        let e = link.run(settle + 60.0, settle, |_| 0.0);
                        let (_, p99, max) = spread(&e.after);
                        assert!(e.forward);
                        assert!(
                            p99 < 100.0,
                            "{rate} Hz, converter {converter_ppm} ppm, phase {phase}, seed \
                             {seed}: p99 {p99:.1} max {max:.1} µs"
                        );
                        worst = worst.max(p99);
                    }
                }
            }
            eprintln!("{rate} Hz under load: worst p99 {worst:.1} µs");
        }
    }

    #[test]
    fn late_tight_samples_cost_little() {
        // Every read that holds a tight sample (a frame that ended within 100 µs of its
        // delivery) is 100 µs late: the window minima at the bottoms are all spoiled, the
        // branches' lines are not. (Not at 400 Hz: there, with byte-wise USB packets, most
        // windows hold a tight sample whose frame end filled a packet, and no sawtooth.)
        for rate in [100, 1000] {
            let link = Link {
                late_tight_ns: 100_000.0,
                ..Link::burst(rate, 20.0, -35.0, 5.3e6)
            };
            let settle = (2.0 * link.beat_s() + 10.0).max(60.0);
            let e = link.run(settle + 60.0, settle, |_| 0.0);
            let (p50, p99, max) = spread(&e.after);
            eprintln!("{rate} Hz, late tight samples: p50 {p50:.1} p99 {p99:.1} max {max:.1}");
            assert!(e.forward);
            assert!(p99 < 100.0, "{rate} Hz: p99 {p99:.1} µs");
        }
    }

    #[test]
    fn before_a_beat_fits_the_memory_the_error_is_the_burst_gcd() {
        // A beat period longer than the memory: the tight minima are too rare; the error is
        // then up to gcd(16 ms, 10 ms) = 2 ms, which this test pins so a change shows.
        let link = Link::burst(100, 20.0, 18.0, 5.3e6); // 2 ppm: 1000 s beat
        let e = link.run(200.0, 60.0, |_| 0.0);
        let (_, _, max) = spread(&e.after);
        assert!(e.forward);
        assert!(max > 300.0 && max < 2_100.0, "max {max} µs");
    }

    #[test]
    fn without_a_converter_every_window_is_tight() {
        let link = Link {
            timer_ms: 0.0,
            ..Link::burst(400, -30.0, 0.0, 0.0)
        };
        let e = link.run(60.0, 5.0, |_| 0.0);
        let (p50, p99, max) = spread(&e.after);
        eprintln!("no converter: p50 {p50:.1} p99 {p99:.1} max {max:.1} µs");
        assert!(e.forward);
        assert!(e.after.iter().all(|&x| x > FLOOR_NS - 10_000.0));
        assert!(p99 < FLOOR_NS / 1e3 + 30.0, "p99 {p99} µs");
    }

    #[test]
    fn drift_changes_are_tracked() {
        // Warm-up: the device's clock gains 2 ppm over 100 s, from 150 s on; then loses them.
        for (sign, phase) in [(1.0, 1.1e6), (-1.0, 7.7e6)] {
            let link = Link::burst(400, 20.0, -35.0, phase);
            let ramp = |t: f64| sign * (t - 150.0).clamp(0.0, 100.0) * 0.02;
            let e = link.run(400.0, 0.0, ramp);
            let per_s = 400;
            let at = |s: usize| (s * per_s).min(e.after.len());
            let window = |from: usize, to: usize| spread(&e.after[at(from)..at(to)]);
            let during = window(150, 250);
            let after = window(300, 400);
            eprintln!(
                "drift ramp {sign:+}: during p99 {:.1} max {:.1} µs, after p99 {:.1} max {:.1} µs",
                during.1, during.2, after.1, after.2
            );
            assert!(e.forward);
            assert!(after.1 < 100.0, "after the ramp: {after:?}");
            assert!(during.1 < 100.0, "during the ramp: {during:?}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 32,
            failure_persistence: None,
            ..proptest::prelude::ProptestConfig::default()
        })]

        /// Any rate, phase and device drift; a converter whose clock differs from the
        /// device's by up to 100 ppm, but enough that a beat period is at most 60 s: 60 s
        /// after three beat periods the stamps are never 130 µs before the truth and their
        /// p99 is under 130 µs, on the loaded host of [`Link::burst`]. Looser than the
        /// acceptance's 100 µs (met at the emulator's drifts and rates, above): over random
        /// drifts, phases and rates (200 Hz too) a few cases in a thousand reach 100–110 µs,
        /// where byte-wise USB packets make a sawtooth with few clean bottoms. (Before the
        /// truth: a bottom lowered onto its branch's line may sit below the clock line, by up
        /// to the noise of that line.)
        #[test]
        fn any_beat_within_the_memory_settles(
            rate in proptest::sample::select(vec![100u32, 200, 400, 1000]),
            device_ppm in -60.0f64..60.0,
            rel in 0.0f64..1.0,
            faster in proptest::bool::ANY,
            phase in 0.0f64..16.0e6,
            seed in 0u64..1000,
        ) {
            let g = gcd(16_000_000, 1_000_000_000 / u64::from(rate)) as f64;
            let slowest = g / 60.0e9 * 1e6;
            let rel = slowest + rel * (100.0 - slowest);
            let converter_ppm = if faster { device_ppm + rel } else { device_ppm - rel };
            let link = Link { seed, ..Link::burst(rate, device_ppm, converter_ppm, phase) };
            let settle = 3.0 * link.beat_s() + 10.0;
            let e = link.run(settle + 60.0, settle, |_| 0.0);
            let (_, p99, max) = spread(&e.after);
            proptest::prop_assert!(e.forward);
            proptest::prop_assert!(e.after.iter().all(|&x| x > -130_000.0), "before the truth");
            proptest::prop_assert!(p99 < 130.0, "p99 {} max {} µs", p99, max);
        }
    }

    fn worst_error(drift: f64, arrival: impl Fn(u64, f64) -> f64) -> f64 {
        let mut m = ClockMapper::new();
        let mut worst: f64 = 0.0;
        for k in 0..60_000u64 {
            let dev = k * 10_000_000;
            let true_host = 1.0e12 + dev as f64 * (1.0 + drift);
            let stamp = m.map(dev, arrival(k, true_host) as u64) as f64;
            if k > 6_000 {
                worst = worst.max((stamp - true_host).abs());
            }
        }
        worst
    }

    #[test]
    fn jittery_arrivals_map_to_the_true_instants() {
        // Device clock 50 ppm fast; each arrival 0.1 to 5 ms late, pseudo-randomly.
        let e = worst_error(50e-6, |k, t| {
            t + 100_000.0 + ((k * 2_654_435_761) % 4_900_000) as f64
        });
        assert!(e < 200_000.0, "error {e} ns");
        let e = worst_error(-30e-6, |k, t| {
            t + 100_000.0 + ((k * 2_654_435_761) % 4_900_000) as f64
        });
        assert!(e < 200_000.0, "error {e} ns");
    }
}
