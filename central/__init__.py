"""relaymap central."""
