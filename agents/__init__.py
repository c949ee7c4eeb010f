"""Off-chain robot and orderer agents, the cost function and the make-or-buy decision."""
