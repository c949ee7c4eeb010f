"""Algorand Python (Puya) contracts, their build, and their compiled artifacts."""
