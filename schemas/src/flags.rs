//! Named bits of `RawImuSample::present` and `FilteredImuSample::flags`.

/// Bits of `RawImuSample::present` / `FilteredImuSample::present`: which fields hold data.
pub mod present {
    /// `acc` holds a measured acceleration.
    pub const ACC: u32 = 1 << 0;
    /// `gyr` holds a measured rate of turn.
    pub const GYR: u32 = 1 << 1;
    /// `mag` holds a measured magnetic field.
    pub const MAG: u32 = 1 << 2;
    /// `quat` holds an orientation (MTi-20/30 only).
    pub const QUAT: u32 = 1 << 3;
    /// `temperature` holds a measured temperature.
    pub const TEMPERATURE: u32 = 1 << 4;
    /// `status_word` holds the device status word.
    pub const STATUS_WORD: u32 = 1 << 5;
    /// `packet_counter` came from the device.
    pub const PACKET_COUNTER: u32 = 1 << 6;
    /// `sample_time_fine` came from the device.
    pub const SAMPLE_TIME_FINE: u32 = 1 << 7;
    /// The inertial pair every filter needs.
    pub const INERTIAL: u32 = ACC | GYR;
}

/// Bits of `FilteredImuSample::flags`: what the filter did for this sample.
pub mod filter {
    /// The filter bank was (re-)initialised from this sample: first sample or new session.
    pub const RESET: u32 = 1 << 0;
    /// Samples were missing before this one (a gap in `seq`); the filter predicted over them.
    pub const GAP: u32 = 1 << 1;
    /// At least one input value was not finite or beyond the triad's `max_abs`; those axes
    /// only predicted.
    pub const NONFINITE_INPUT: u32 = 1 << 2;
    /// The adaptive factor was below 1 on at least one triad (a manoeuvre or an outlier).
    pub const ADAPTIVE_ACTIVE: u32 = 1 << 3;
    /// The robust statistic exceeded c1 on at least one triad (α = α_min).
    pub const OUTLIER: u32 = 1 << 4;
    /// A non-finite or runaway state or covariance was re-initialised from this sample.
    pub const DIVERGENCE_RESET: u32 = 1 << 5;
    /// The driver session changed with this sample.
    pub const NEW_SESSION: u32 = 1 << 6;
    /// R̂ hit its lower or upper clamp on at least one axis.
    pub const R_CLAMPED: u32 = 1 << 7;
    /// The sample arrived without acc or gyr; the filter passed it through unchanged.
    pub const PASSTHROUGH: u32 = 1 << 8;
}
