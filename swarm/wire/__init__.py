"""The wire format: every key expression and every message with its versioned msgpack encoding."""
