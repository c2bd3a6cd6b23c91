"""The world side of dipole-swarm: the pymunk physics of the robots (:mod:`world.physics`) and the
world process behind the runtime's messages (:mod:`world.process`). Import the modules you need;
this package imports nothing on its own."""
