"""The Khan (2015) study: a client of the workbench's public API.

Where each thesis chapter lives:

* chapter 3 (model): ``ch3.py`` (claims on the symbolic model of ``urdf/thesis_arm.urdf``);
* chapter 4 (observer design): ``workbench design observer`` (generic tool) and ``ch5.py``'s
  observer-stability claims;
* chapter 5 (controller and observers): ``controller.py`` (5.4)-(5.11), ``observers.py``
  (5.28)-(5.29), (5.40), ``components.py`` (both as workbench components), ``ch5.py``
  (claims), ``scenarios/ch5-*.toml``;
* chapter 6 (synchronization): ``sync.py``, ``sync_sim.py``, ``ch6.py``, ``scenarios/ch6-sync.toml``.

The folder is a Python package; :func:`workbench.io.files.load_module` imports its files by path
(as ``khan2015.<module>``), which is how scenario files (``function = "...:name"``), claims
sources and tests reach it.
"""
