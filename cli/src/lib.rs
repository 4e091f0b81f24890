//! mti-cli
