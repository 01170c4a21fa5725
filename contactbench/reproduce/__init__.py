"""The thesis' tables and figures, re-run and printed beside the thesis' numbers.

One module per table or figure family:

- :mod:`contactbench.reproduce.stocs`: STOCS, Tables 4.1 (2-D) and 4.2 (3-D) and the
  oracle comparison of Figs. 4.7 / 4.8; tasks are data in ``stocs_tasks.yaml``.
- :mod:`contactbench.reproduce.stocs.plot`: their figures.

The command line is ``contactbench reproduce <table>`` (see :mod:`contactbench.cli`).
"""
