//! Integration and property tests of the workspace live in `tests/`. This library only
//! compiles the README's Rust examples as doctests, so the README stays true.
#![doc = include_str!("../../README.md")]
