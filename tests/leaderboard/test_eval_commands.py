"""The page's ``contactbench eval`` commands, run as printed, give an accepted submission."""

from __future__ import annotations

import html
import json
import re
import shlex

import httpx
from typer.testing import CliRunner

from contactbench.cli import app
from contactbench.leaderboard.cli import leaderboard_app
from tests.leaderboard.lb_helpers import PIVOT

runner = CliRunner()


def _page_commands(url: str) -> list[list[str]]:
    page = httpx.get(f"{url}/env/Pivot-v0").text
    block = re.search(r"<pre>(.*?)</pre>", page, re.S).group(1)
    return [shlex.split(html.unescape(line)) for line in block.splitlines() if line.strip()]


def test_the_pages_commands_run_as_printed_are_accepted(tmp_path, live_server, monkeypatch):
    cmds = _page_commands(live_server.url)
    assert len(cmds) == 6
    # The smoke protocol fixes one object; the page must say so on every line.
    for argv in cmds:
        assert argv[:2] == ["contactbench", "eval"]
        assert json.loads(argv[argv.index("--env-kwargs") + 1]) == {"objects": ["peg"]}
    monkeypatch.chdir(tmp_path)
    outs = []
    for argv in cmds:
        argv = ["open-loop" if a == "POLICY" else a for a in argv[1:]]
        r = runner.invoke(app, argv)
        assert r.exit_code == 0, r.output
        outs.append(str(tmp_path / argv[argv.index("--out") + 1]))
    # The same condition without the protocol's env kwargs is refused, and told the flag.
    bare = cmds[0][1:]
    i = bare.index("--env-kwargs")
    bare = ["open-loop" if a == "POLICY" else a for a in bare[:i] + bare[i + 2:]]
    bare[bare.index("--out") + 1] = "bare.json"
    assert runner.invoke(app, bare).exit_code == 0
    r = runner.invoke(leaderboard_app, ["submit", "bare.json", *outs[1:], "--method", "bare",
                                        "--server", live_server.url])
    assert r.exit_code == 2, r.output
    assert "--env-kwargs" in r.output and "objects" in r.output
    r = runner.invoke(leaderboard_app, ["submit", *outs, "--method", "as-printed",
                                        "--server", live_server.url])
    assert r.exit_code == 0, r.output
    listed = httpx.get(f"{live_server.url}/api/entries", params={"env": PIVOT}).json()
    assert [(e["method"], e["status"]) for e in listed["entries"]] == [("as-printed", "scored")]


def test_eval_env_kwargs_errors_say_what_to_pass(tmp_path):
    base = ["eval", "--env", PIVOT, "--episodes", "1", "--out", str(tmp_path / "x.json")]
    r = runner.invoke(app, [*base, "--env-kwargs", "{nope"])
    assert r.exit_code == 2 and "--env-kwargs must be a JSON object" in r.output
    r = runner.invoke(app, [*base, "--env-kwargs", "[1]"])
    assert r.exit_code == 2 and "--env-kwargs" in r.output
    r = runner.invoke(app, [*base, "--env-kwargs", '{"objects": ["nope"]}'])
    assert r.exit_code == 2 and "subset of" in r.output
    r = runner.invoke(app, [*base, "--env-kwargs", '{"bogus": 1}'])
    assert r.exit_code == 2 and "bogus" in r.output
    assert not (tmp_path / "x.json").exists()
