"""Compiled contracts: TEAL, ARC-56 specs and typed clients."""
