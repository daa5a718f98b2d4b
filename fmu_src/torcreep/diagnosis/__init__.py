"""Measured data: formats, candidate extensions, fitting, adequacy, report."""
