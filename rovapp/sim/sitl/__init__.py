"""The real ArduSub firmware (SITL) as the simulator's autopilot, over ArduPilot's JSON physics.

``[sim] autopilot = "sitl"``: the firmware (``--model JSON:127.0.0.1``) runs its own mixer,
controllers, EKF and failsafes; rovapp's tank, thruster model and 6-DOF dynamics are its
physics, and the Ping devices stay rovapp's on the same world.

- :mod:`~rovapp.sim.sitl.protocol`: servo frames and state lines, as bytes;
- :mod:`~rovapp.sim.sitl.physics`: the protocol core that steps the vehicle per frame;
- :mod:`~rovapp.sim.sitl.backend`: the UDP socket, the lockstep and real-time drivers;
- :mod:`~rovapp.sim.sitl.firmware`: the firmware process of one run;
- :mod:`~rovapp.sim.sitl.instances`: instance ports, a free instance, ending a process group;
- :mod:`~rovapp.sim.sitl.config`: ``[sim.sitl]``.

Importing this package imports none of them (the config loads :mod:`.config` alone).
"""
