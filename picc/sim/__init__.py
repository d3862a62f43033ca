"""picc's simulator: the physical side of the paper's experiments (Section 5).

Kept apart, so that a controller is composed with the plant and never
subclassed from it, and only the loop owns time:

* :mod:`picc.sim.plant` — the kinematic bicycle model, pure functions over numpy arrays;
* :mod:`picc.sim.road`, :mod:`picc.sim.cars` — the world's geometry and the car catalogue;
* :mod:`picc.sim.laws` — the laws the automata name (g_x, f_x, g_y, f_y);
* :mod:`picc.sim.sensors`, :mod:`picc.sim.joinrule` — the low-level layer's view of the world;
* :mod:`picc.sim.scenario`, :mod:`picc.sim.tomlpos` — TOML scenarios, S0xxx diagnostics;
* :mod:`picc.sim.compiled`, :mod:`picc.sim.prepare` — the generated controllers, cached;
* :mod:`picc.sim.loop` — owns time: controllers, laws, plant and bus in order;
* :mod:`picc.sim.metrics`, :mod:`picc.sim.report`, :mod:`picc.sim.plots`.

See ``docs/simulator.md``.
"""
