"""Figures in the report's style and the explorer (Dash)."""
