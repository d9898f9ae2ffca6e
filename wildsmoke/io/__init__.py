"""Formats: reading inputs and writing stage outputs atomically, with provenance."""
