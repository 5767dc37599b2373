//! Shared helpers for the integration tests (fixture generation, CLI runner).
