//! mti-tests
