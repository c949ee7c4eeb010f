"""Deployment to any network, and the embedded devnet (devnet/)."""
