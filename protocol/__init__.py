"""relaymap protocol."""
