"""Maintainer tooling: shipping policies, tuning, sweeps and the generated results pages."""
