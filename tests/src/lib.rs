//! Workspace-level integration tests for fogvo live in `integration/`; this library is empty.
