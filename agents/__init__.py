"""relaymap agents."""
