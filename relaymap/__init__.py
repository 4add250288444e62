"""relaymap relaymap."""
