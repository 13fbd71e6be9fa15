//! Shared helpers for the rotorhil integration tests.
