"""The contactbench leaderboard: protocol, scoring, store, sandboxed verification, web app.

- :mod:`~contactbench.leaderboard.protocol`: versioned evaluation protocols
  (conditions, public development seeds, hidden evaluation seeds);
- :mod:`~contactbench.leaderboard.scoring`: per-condition success rates,
  IQM and stratified-bootstrap CIs;
- :mod:`~contactbench.leaderboard.store`: the SQLAlchemy store and its migrations;
- :mod:`~contactbench.leaderboard.submissions`: the checks every entry passes;
- :mod:`~contactbench.leaderboard.verify`: evaluating untrusted policy packages;
- :mod:`~contactbench.leaderboard.server`: the FastAPI app (``create_app``);
- :mod:`~contactbench.leaderboard.cli`: ``contactbench leaderboard ...``.

Import the submodules; this package imports nothing heavy by itself.
"""
