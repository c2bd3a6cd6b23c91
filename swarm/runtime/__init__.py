"""The runtime on top of world and agent: the launcher, the in-process runner, scenario slots and the one function that runs a scenario."""
