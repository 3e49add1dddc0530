"""The online decision service (later issue)."""
