//! Integration and property tests live in `tests/`.
