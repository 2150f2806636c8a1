"""The engine: runs an expanded plan on the instruments, step by step, unit by unit."""
