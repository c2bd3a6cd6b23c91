"""One module per controller; the registry (:mod:`swarm.control.registry`) names them."""
