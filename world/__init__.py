"""relaymap world."""
