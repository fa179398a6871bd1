"""The sweep runner behind ``benchmarks/sweep.py``: cells, experiments, a results store and execution backends.

An experiment (``runner.experiments``) is a named grid of cells (``runner.cells.Cell``), a cell function that
turns one cell into result rows, and a report; ``runner.sweep`` runs the unfinished cells of a grid on a
backend (``runner.backends``: a local process pool, or Ray) and files each finished cell's rows atomically
(``runner.store``).
"""
