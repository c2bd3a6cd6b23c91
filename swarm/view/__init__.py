"""The live view of a running world (``swarm view``): an observer over the transport and the wire
(never the world package), a browser page served by the standard library, and optionally a
Foxglove WebSocket server."""
