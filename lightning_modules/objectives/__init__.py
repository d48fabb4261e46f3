"""Objectives shared by the method families (best-of-many reducers, optimistic buffer, ...)."""
