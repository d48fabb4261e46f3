"""On-disk data formats."""
