"""The runtime on top of world and agent: the launcher, the in-process runner and the one
function that runs a scenario (:func:`swarm.runtime.run.run_scenario`)."""
