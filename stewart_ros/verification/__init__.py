"""Independent checks of the platform model against other physics engines (test/benchmark extras)."""
