"""The benchmarks' code behind ``benchmarks/sweep.py`` and the other scripts of ``benchmarks/``.

An experiment (``runner.experiments``) is a named grid of cells (``runner.cells.Cell``), a cell function that
turns one cell into result rows (``runner.train``: learners, built by ``make_learner`` and reopened by
``load_learner``; ``runner.flow_cells``: flows), and a report (``runner.reporting``: RESULTS.md sections, tables,
plots).  ``runner.dispatch`` runs the unfinished cells of a grid on a backend (``runner.backends``: a local
process pool, or Ray; ``runner.execute``: one cell in a worker) and files each finished cell's rows atomically
(``runner.store``), stamped with what made them (``runner.provenance``).

``benchmarks/`` is the folder the scripts run from, so ``runner`` is importable there with no installation;
tests get it from pytest's ``pythonpath`` setting (pyproject.toml).
"""
