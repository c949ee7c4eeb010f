"""The Goldberg hex grid and the pymunk lunar mapping simulation."""
