"""Control: agent state and neighbour types, the fields (numpy reference + numba kernels), the
safety filter, the controllers and their registry. Pure computation: no transport, physics or
plotting."""
