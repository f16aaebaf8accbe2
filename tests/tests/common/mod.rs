//! Helpers shared by the integration tests: a counting allocator for the allocation
//! tests and deliberately wrong formation maps for the conformance tests.
#![allow(dead_code)]

pub mod alloc;
pub mod mutants;
