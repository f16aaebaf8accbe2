//! Integration and property tests of the workspace live in `tests/`. This library only
//! compiles the Rust examples of the README and of the guide (`docs/guide/src`) as
//! doctests, so the documentation stays true.
#![doc = include_str!("../../README.md")]
// The README and the guide are written for a Markdown viewer: their unit brackets
// (`[m]`, `[s]`) are text, not intra-doc links.
#![allow(rustdoc::broken_intra_doc_links)]

/// The guide's chapters, one module each, so that their code blocks are doctests.
pub mod guide {
    #[doc = include_str!("../../docs/guide/src/introduction.md")]
    pub mod introduction {}
    #[doc = include_str!("../../docs/guide/src/scenarios.md")]
    pub mod scenarios {}
    #[doc = include_str!("../../docs/guide/src/outputs.md")]
    pub mod outputs {}
    #[doc = include_str!("../../docs/guide/src/formations.md")]
    pub mod formations {}
    #[doc = include_str!("../../docs/guide/src/control.md")]
    pub mod control {}
    #[doc = include_str!("../../docs/guide/src/safety.md")]
    pub mod safety {}
    #[doc = include_str!("../../docs/guide/src/python.md")]
    pub mod python {}
    #[doc = include_str!("../../docs/guide/src/analysis.md")]
    pub mod analysis {}
    #[doc = include_str!("../../docs/guide/src/robots.md")]
    pub mod robots {}
    #[doc = include_str!("../../docs/guide/src/robustness.md")]
    pub mod robustness {}
    #[doc = include_str!("../../docs/guide/src/performance.md")]
    pub mod performance {}
}
