//! The developer tooling of mti-shm, behind the `mti-dev` binary (not shipped with the
//! operator's `mti`): [`bench`] measures the performance figures of `BENCHMARKS.md`, each
//! beside a baseline run in the same process ([`bench::BenchArgs`], [`bench::run`]; the
//! baseline pipelines' processes are [`bench::roles`]); [`soak`] runs the serial pipeline
//! with faults for a long time and accounts for every lost frame ([`soak::SoakArgs`],
//! [`soak::run`]).

pub mod bench;
pub mod soak;
