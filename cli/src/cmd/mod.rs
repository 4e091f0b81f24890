//! The `mti` subcommands, one module each.

pub mod echo;
pub mod hz;
pub mod up;
