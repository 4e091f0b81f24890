//! The in-process figures, each with a baseline measured in the same process: filter update
//! cost per algorithm (against a fixed-gain scalar update of the same six axes), Xbus decode
//! throughput (against a memcpy of the same bytes), and the Allan analysis of an hour at
//! 100 Hz on six axes (against the naive O(N·m) definition at the shortest taus).

use mti_driver::xbus::typical::TypicalStreamError;
use mti_driver::xbus::{FrameDecoder, MtData2};
use mti_filter::allan::{AllanError, AllanOptions, TauSpec, analyse_axis, oadev, oadev_naive};
use mti_filter::config::FilterConfig;
use mti_filter::filters::{BuildError, StepInput, StepOutput, build};
use mti_schemas::Algorithm;
use std::hint::black_box;
use std::time::Instant;
use thiserror::Error;

/// Why an in-process figure could not be measured.
#[derive(Debug, Error)]
pub enum InprocError {
    /// A filter algorithm could not be built with the default configuration.
    #[error("building {algorithm}: {source}")]
    Build {
        /// The algorithm.
        algorithm: Algorithm,
        /// Why.
        source: BuildError,
    },
    /// The typical Xbus stream could not be encoded.
    #[error(transparent)]
    Typical(#[from] TypicalStreamError),
    /// Frames of the typical stream did not decode.
    #[error("{bad} test frames did not decode")]
    Undecodable {
        /// How many.
        bad: u64,
    },
    /// The Allan analysis refused the synthetic record.
    #[error("Allan analysis of the synthetic record: {0}")]
    Allan(#[source] AllanError),
    /// The averaging factors of the naive baseline could not be computed.
    #[error("averaging factors of the synthetic record: {0}")]
    AveragingFactors(#[source] AllanError),
}

/// A small deterministic generator of standard normal numbers (xorshift64* + Box–Muller),
/// so the bench needs no random-number crate.
pub(super) struct Normal {
    state: u64,
    spare: Option<f64>,
}

impl Normal {
    /// Seeded (any seed; 0 is replaced).
    pub(super) fn new(seed: u64) -> Self {
        Self {
            state: seed.max(1),
            spare: None,
        }
    }

    fn uniform(&mut self) -> f64 {
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        let v = self.state.wrapping_mul(0x2545_f491_4f6c_dd1d);
        ((v >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// The next N(0, 1) value.
    pub(super) fn sample(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u, v) = (self.uniform(), self.uniform());
        let r = (-2.0 * u.ln()).sqrt();
        let t = std::f64::consts::TAU * v;
        self.spare = Some(r * t.sin());
        r * t.cos()
    }
}

/// Best time of `runs` calls of `f`, s.
fn best(runs: usize, mut f: impl FnMut() -> u64) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        let t = Instant::now();
        black_box(f());
        best = best.min(t.elapsed().as_secs_f64());
    }
    best
}

/// ns per 6-axis update of each algorithm, and of the fixed-gain baseline.
pub(super) struct FilterCost {
    /// (algorithm, ns per update).
    pub algorithms: Vec<(Algorithm, f64)>,
    /// The baseline: y ← y + k (z − y) on six axes, ns per update.
    pub baseline_ns: f64,
}

/// Filter update cost over `samples` synthetic 100 Hz samples at rest with noise.
pub(super) fn filter_cost(samples: usize, runs: usize) -> Result<FilterCost, InprocError> {
    let c = FilterConfig::default();
    let (sg, sa) = (c.gyr.noise_density * 10.0, c.acc.noise_density * 10.0);
    let mut n = Normal::new(7);
    let inputs: Vec<StepInput> = (0..samples)
        .map(|_| StepInput {
            dt_s: 0.01,
            missed: 0,
            gyr: [
                0.01 + sg * n.sample(),
                -0.02 + sg * n.sample(),
                0.03 + sg * n.sample(),
            ],
            acc: [
                0.05 + sa * n.sample(),
                -0.1 + sa * n.sample(),
                9.81 + sa * n.sample(),
            ],
        })
        .collect();
    let per = |secs: f64| secs * 1e9 / samples as f64;
    let mut state = [0.0f64; 6];
    let mut out = StepOutput::default();
    let baseline = best(runs, || {
        const K: f64 = 0.02;
        for input in &inputs {
            let input = black_box(input);
            for i in 0..3 {
                state[i] += K * (input.gyr[i] - state[i]);
                state[i + 3] += K * (input.acc[i] - state[i + 3]);
            }
            out.gyr.copy_from_slice(&state[..3]);
            out.acc.copy_from_slice(&state[3..]);
            black_box(&out);
        }
        0
    });
    let mut algorithms = Vec::new();
    for alg in Algorithm::ALL {
        let cfg = FilterConfig {
            algorithm: alg,
            ..FilterConfig::default()
        };
        let mut f = build(&cfg, 100.0).map_err(|source| InprocError::Build {
            algorithm: alg,
            source,
        })?;
        f.init(&inputs[0].gyr, &inputs[0].acc, &mut out);
        let t = best(runs, || {
            for input in &inputs {
                f.step(black_box(input), &mut out);
                black_box(&out);
            }
            out.flags as u64
        });
        algorithms.push((alg, per(t)));
    }
    Ok(FilterCost {
        algorithms,
        baseline_ns: per(baseline),
    })
}

/// Xbus decode throughput (the driver's path: framing + `MtData2::decode_into`) and a memcpy
/// of the same bytes, MB/s.
pub(super) fn decode_mbps(frames: usize, runs: usize) -> Result<(f64, f64), InprocError> {
    let buf = mti_driver::xbus::typical::typical_stream(frames)?;
    const CHUNK: usize = 4096;
    let mut reused = MtData2::default();
    let mut bad = 0u64;
    let decode = best(runs, || {
        let mut d = FrameDecoder::new();
        let mut acc = 0u64;
        for chunk in buf.chunks(CHUNK) {
            d.push(chunk);
            while let Some(f) = d.next_frame() {
                if reused.decode_into(black_box(f.payload)).is_err() {
                    bad += 1;
                }
                acc = acc.wrapping_add(u64::from(reused.packet_counter.unwrap_or(0)));
                black_box(&reused);
            }
        }
        acc
    });
    if bad != 0 {
        return Err(InprocError::Undecodable { bad });
    }
    let mut dst = vec![0u8; buf.len()];
    let copy = best(runs, || {
        for (d, s) in dst.chunks_mut(CHUNK).zip(buf.chunks(CHUNK)) {
            d.copy_from_slice(black_box(s));
        }
        black_box(&dst);
        u64::from(dst[dst.len() / 2])
    });
    let mb = buf.len() as f64 / 1e6;
    Ok((mb / decode, mb / copy))
}

/// Allan timings on six synthetic axes of `samples` at 100 Hz (white noise plus a random
/// walk), s: the curve (`oadev`, 10 taus per decade), the full analysis (`analyse_axis`:
/// curve, confidence intervals, noise terms), and the baseline (`oadev_naive`, the O(N·m)
/// definition, at the same taus up to m = 10).
pub(super) struct AllanTimes {
    /// `oadev` of six axes, s.
    pub curve_s: f64,
    /// `analyse_axis` of six axes, s.
    pub analysis_s: f64,
    /// The naive baseline on six axes, s.
    pub naive_s: f64,
}

/// Times the Allan analysis (best of `runs`).
pub(super) fn allan(samples: usize, runs: usize) -> Result<AllanTimes, InprocError> {
    let fs: f64 = 100.0;
    let mut n = Normal::new(11);
    let axes: Vec<Vec<f64>> = (0..6)
        .map(|a| {
            let mut walk = 0.0;
            (0..samples)
                .map(|_| {
                    walk += 3e-6 / fs.sqrt() * n.sample();
                    0.01 * a as f64 + 5e-3 * n.sample() + walk
                })
                .collect()
        })
        .collect();
    let spec = TauSpec::PerDecade(10);
    let mut err = None;
    let curve_s = best(runs, || {
        let mut k = 0;
        for y in &axes {
            match oadev(y, fs, &spec) {
                Ok(c) => k += c.adev.len() as u64,
                Err(e) => err = Some(e),
            }
        }
        k
    });
    let options = AllanOptions::default();
    let analysis_s = best(runs, || {
        let mut k = 0;
        for y in &axes {
            match analyse_axis(y, fs, &options) {
                Ok(c) => k += c.adev.len() as u64,
                Err(e) => err = Some(e),
            }
        }
        k
    });
    if let Some(e) = err {
        return Err(InprocError::Allan(e));
    }
    let ms: Vec<usize> = mti_filter::allan::averaging_factors(&spec, samples, fs)
        .map_err(InprocError::AveragingFactors)?
        .into_iter()
        .filter(|&m| m <= 10)
        .collect();
    let naive_s = best(runs.min(2), || {
        let mut k = 0;
        for y in &axes {
            for &m in &ms {
                if oadev_naive(y, fs, m).is_some() {
                    k += 1;
                }
            }
        }
        k
    });
    Ok(AllanTimes {
        curve_s,
        analysis_s,
        naive_s,
    })
}
