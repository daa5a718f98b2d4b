"""Scenario files and study runs (profiles, summaries, figures)."""
