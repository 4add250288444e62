"""relaymap scenarios."""
