"""Simulation: continuous runs on the generated C, sampled-data runs, MuJoCo, sweeps and worst case.

Modules, in the order a run uses them::

    simulation.py        simulate / simulate_design / run_scenario and `workbench simulate`
      integrate.py         CVODES: options, segments between breaks, failures, the compiled rhs
      signals.py           a run's signals, summary and parameters from its state history
      results.py           SimulationResult and its files (trajectory.csv, summary.json)
      figures.py           the figures of a run and of a comparison
    sampled.py           the sampled-data loop (the controller at a fixed rate) and its sweep runner
      sampled_settings.py  the [sampling], [sensor], [actuator] tables
      sampled_parts.py     plant alone, compiled step, sensor, actuator, events, held signals
      sampled_loop.py      the whole loop in one compiled C call (plant_solver = "dopri5")
    mujoco_plant.py      the sampled-data loop on MuJoCo's physics, and the model check
      mujoco_settings.py   the [plant] and [mujoco] tables
      mujoco_loop.py       the MuJoCo loop in one compiled C call
    sweep.py             sweep() (also ``wb.sweep(...)``) and `workbench sweep`
      sweep_plan.py        distributions, varied names, the run table, each run's (p, x0)
      sweep_runner.py      one compiled design, integrators reused across runs; metrics
      sweep_workers.py     serial, local processes, Dask; Ctrl-C
      sweep_result.py      SweepResult and its files
    worst_case.py        worst-case search over a box (a falsification certificate)
"""
