"""``docs/performance.md``: its sections, rendered from the results."""
