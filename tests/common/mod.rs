//! Shared helpers of the integration tests (`mod common;` in each test file).
//! The oracle client is mxt-oracle's, the same one `mxt parity` uses.
#![allow(dead_code, unused_imports)]

pub use mxt_oracle::client as oracle;

pub use oracle::{Contact, Efc, Field, Fields, Model, Oracle};
