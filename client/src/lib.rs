//! mti-client
