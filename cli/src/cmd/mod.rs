//! The `mti` subcommands, one module each.

pub mod allan;
pub mod doctor;
pub mod echo;
pub mod eval;
pub mod hz;
pub mod record;
pub mod up;
pub mod view;
