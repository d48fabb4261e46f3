"""Figures logged by the method families (matplotlib, no Lightning)."""
