//! Integration and property tests of the workspace live in `tests/`. This library only
//! compiles the README's Rust examples as doctests, so the README stays true.
#![doc = include_str!("../../README.md")]
// The README is written for a Markdown viewer: its unit brackets (`[m]`, `[s]`) are text,
// not intra-doc links.
#![allow(rustdoc::broken_intra_doc_links)]
