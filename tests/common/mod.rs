//! Shared helpers of the integration tests (`mod common;` in each test file).
//! Not every test uses every helper.
#![allow(dead_code, unused_imports)]

pub mod oracle;

pub use oracle::{Contact, Efc, Field, Fields, Model, Oracle};
