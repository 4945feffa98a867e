"""pytest configuration for the conformance tests (nothing shared yet)."""
