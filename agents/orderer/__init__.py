"""The service orderer's agent: quotes (make or buy), orders, validation and acceptance."""
