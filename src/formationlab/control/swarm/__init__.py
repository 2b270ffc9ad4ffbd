"""control/swarm."""
