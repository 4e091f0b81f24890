//! The `mti` subcommands, one module each.

pub(crate) mod allan;
pub(crate) mod doctor;
pub(crate) mod echo;
pub(crate) mod eval;
pub(crate) mod hz;
pub(crate) mod record;
pub(crate) mod up;
pub(crate) mod view;
