"""``swarm sweep``: the plan, every run's digest against a separate run, the statistics, an
interrupted sweep resumed, bad ``--set`` refused before anything runs, plots, ``--no-record``,
and the bench (its ratio printed, never asserted)."""

from __future__ import annotations

import csv
import json
import math
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import numpy as np
import pytest
from scipy import stats

from beaconswarm.launcher import scenarios
from beaconswarm.launcher.lab import sweep
from beaconswarm.launcher.cli import main
from beaconswarm.launcher.errors import UsageError
from beaconswarm.launcher.testing import run as run_scenario

LOSSES = (0.0, 0.3, 0.6)
SEEDS = range(1, 11)
DURATION = 1.0


def swarm(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "beaconswarm.launcher.cli", *argv], capture_output=True, text=True, timeout=timeout)


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as file:
        return list(csv.DictReader(file))


def lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


# --------------------------------------------------------------------------- parsing


def test_seeds_are_ranges_single_seeds_and_lists():
    assert sweep.parse_seeds("1..3") == (1, 2, 3)
    assert sweep.parse_seeds("5") == (5,)
    assert sweep.parse_seeds("1,5,9") == (1, 5, 9)
    assert sweep.parse_seeds("1..3,2,7") == (1, 2, 3, 7)  # each seed once, in order
    for bad in ("3..1", "a..b", "-1", "0..100000000"):
        with pytest.raises(UsageError, match="--seeds"):
            sweep.parse_seeds(bad)


def test_set_values_are_toml_values_split_at_top_level_commas():
    assert sweep.parse_set("radio.loss.p=0.3,inf,1") == ("radio.loss.p", (0.3, math.inf, 1))
    assert sweep.parse_set('localization.method="lsq",best') == ("localization.method", ("lsq", "best"))
    assert sweep.parse_set("x=true,[1, 2],{p = 0.1},\"a,b\"") == ("x", (True, [1, 2], {"p": 0.1}, "a,b"))
    assert sweep.parse_key("robots[*].pose[2]") == (("key", "robots"), ("all", None), ("key", "pose"), ("index", 2))
    for bad in ("radio.loss.p", "=1", "radio.loss.p=0.1,,0.2", "robots[x].id=1", "seed=1,2", "a b=1"):
        with pytest.raises(UsageError):
            sweep.parse_set(bad)


def test_a_setting_edits_the_canonical_tree_and_loads_like_a_file():
    base = scenarios.demo()
    s = sweep.apply_setting(base, [("robots[*].speed_noise", 0.05), ("radio.latency", 2), ("localization.method", "lsq")])
    assert [r.speed_noise for r in s.robots] == [0.05, 0.05]
    assert (s.radio.latency, s.localization.method) == (2, "lsq")
    assert sweep.apply_setting(base, []) == base
    # the id is the setting's, whatever the order of the --set options
    assert sweep.setting_id([("a", 1), ("b", "x")]) == sweep.setting_id([("b", "x"), ("a", 1)])
    assert sweep.setting_id([("a", 1)]) != sweep.setting_id([("a", 2)])


# --------------------------------------------------------------------------- a sweep of 30 runs


@pytest.fixture(scope="module")
def sweep_30(tmp_path_factory) -> Path:
    """3 settings x 10 seeds of the demo (1 simulated s each), in-process runs, two jobs."""
    out = tmp_path_factory.mktemp("sweep") / "demo"
    jobs = str(min(2, sweep.cores()))
    code = main(["sweep", "demo", "--seeds", f"{SEEDS[0]}..{SEEDS[-1]}", "--set", "radio.loss.p=" + ",".join(map(str, LOSSES)),
                 "--set", f"duration={DURATION}", "--inproc", "--jobs", jobs, "--plot", "localization.rmse", "--out", str(out)])
    assert code == 0
    return out


def test_every_run_of_the_sweep_has_the_digest_of_a_separate_run(sweep_30, tmp_path):
    rows = read_csv(sweep_30 / "results.csv")
    assert len(rows) == len(LOSSES) * len(SEEDS) == 30
    assert len(lines(sweep_30 / "runs.jsonl")) == 30
    settings = json.loads((sweep_30 / "settings.json").read_text())
    assert sorted(v["radio.loss.p"] for v in settings.values()) == list(LOSSES)
    demo = scenarios.demo()
    for row in rows:
        p = float(row["set:radio.loss.p"])
        # the same setting built independently of the sweep's TOML editing
        s = msgspec.structs.replace(demo, duration=DURATION, radio=msgspec.structs.replace(
            demo.radio, loss=msgspec.structs.replace(demo.radio.loss, p=p)))
        view = run_scenario(s, tmp_path / "one.mcap", seed=int(row["seed"]))
        assert view.digest == row["digest"], (row["setting_id"], row["seed"])
        assert (sweep_30 / "runs" / f"{row['setting_id']}-seed{row['seed']}.mcap").is_file()
    # different settings and seeds give different runs
    assert len({row["digest"] for row in rows}) == 30


def test_the_statistics_are_those_of_the_table(sweep_30):
    rows = read_csv(sweep_30 / "results.csv")
    summary = json.loads((sweep_30 / "summary.json").read_text())
    assert len(summary["settings"]) == 3
    for metric in ("localization.rmse", "radio.delivery_ratio", "radio.dropped.loss"):
        for setting in summary["settings"]:
            x = np.array([float(r[metric]) for r in rows if r["setting_id"] == setting["id"]])
            st = setting["metrics"][metric]
            half = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))
            assert st["n"] == len(x) == 10
            assert st["mean"] == pytest.approx(x.mean(), rel=1e-12)
            assert st["std"] == pytest.approx(x.std(ddof=1), rel=1e-12)
            assert (st["ci_low"], st["ci_high"]) == pytest.approx((x.mean() - half, x.mean() + half), rel=1e-12)
    lossless = next(s for s in summary["settings"] if s["setting"]["radio.loss.p"] == 0.0)
    assert lossless["metrics"]["radio.dropped.loss"]["mean"] == 0  # a reason that dropped nothing is 0
    assert json.loads((sweep_30 / "results.json").read_text())[0]["digest"] == rows[0]["digest"]


def test_plot_writes_a_png(sweep_30):
    assert (sweep_30 / "localization.rmse.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_same_sweep_again_runs_nothing(sweep_30, capsys):
    code = main(["sweep", "demo", "--seeds", "1..10", "--set", "radio.loss.p=0.0,0.3,0.6", "--set", "duration=1.0",
                 "--inproc", "--out", str(sweep_30), "--show", "localization.rmse"])
    captured = capsys.readouterr()
    assert code == 0
    assert "skipped 30 runs" in captured.err and "ran 0, skipped 30" in captured.out
    assert len(lines(sweep_30 / "runs.jsonl")) == 30
    assert captured.out.count("localization.rmse ") == 3  # one line per setting: --show


# --------------------------------------------------------------------------- interrupted, resumed


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_an_interrupted_sweep_resumes_with_the_missing_runs_only(tmp_path, jobs):
    if int(jobs) > sweep.cores():
        pytest.skip("needs 2 cores")
    out = tmp_path / "sweep"
    argv = ["sweep", "demo", "--seeds", "1..40", "--set", "duration=4", "--set", "radio.loss.p=0.1,0.3",
            "--inproc", "--jobs", jobs, "--out", str(out)]
    runs = out / "runs.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "beaconswarm.launcher.cli", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while len(lines(runs)) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr + stdout
    assert "interrupted" in stderr
    done = lines(runs)
    assert 3 <= len(done) < 80
    recordings = {f"{r['setting_id']}-seed{r['seed']}": out / r["recording"] for r in done}
    mtimes = {name: path.stat().st_mtime_ns for name, path in recordings.items()}

    again = swarm(*argv)
    assert again.returncode == 0, again.stderr
    assert f"skipped {len(done)} runs" in again.stderr
    assert f"ran {80 - len(done)}, skipped {len(done)}" in again.stdout
    final = lines(runs)
    assert len(final) == 80 and final[:len(done)] == done  # the first ones kept, not run again
    assert len({(r["setting_id"], r["seed"]) for r in final}) == 80
    assert {name: path.stat().st_mtime_ns for name, path in recordings.items()} == mtimes
    assert len(read_csv(out / "results.csv")) == 80


# --------------------------------------------------------------------------- bad input, no recording


@pytest.mark.parametrize("setting, key", [
    ("radio.colour=1", "radio.colour"),
    ("radio.latency=abc", "radio.latency"),
    ("radio.loss.p=0.5,2", "radio.loss.p"),
    ("robots[7].speed_noise=0.1", "robots[7]"),
])
def test_a_bad_setting_is_refused_before_anything_runs(tmp_path, capsys, setting, key):
    out = tmp_path / "sweep"
    code = main(["sweep", "demo", "--seeds", "1..3", "--set", setting, "--inproc", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert key in err and setting.split("=", 1)[1].split(",")[-1] in err
    assert "Traceback" not in err
    assert not out.exists()


def test_more_jobs_than_cores_and_an_unknown_plot_metric_are_refused(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "demo", "--jobs", str(sweep.cores() + 1), "--inproc", "--out", str(out)]) == 2
    assert "--jobs" in capsys.readouterr().err
    assert main(["sweep", "demo", "--plot", "colour", "--inproc", "--out", str(out)]) == 2
    assert "--plot colour" in capsys.readouterr().err
    assert not out.exists()


def test_no_record_leaves_no_recording(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(["sweep", "demo", "--seeds", "1,2", "--set", "duration=0.5", "--inproc", "--no-record", "--out", str(out)])
    assert code == 0
    assert not list(out.rglob("*.mcap"))
    assert sorted(p.name for p in out.iterdir()) == ["results.csv", "results.json", "runs.jsonl", "settings.json", "summary.json"]
    rows = lines(out / "runs.jsonl")
    assert len(rows) == 2 and all(r["recording"] is None and r["digest"] for r in rows)
    # the same sweep recording now: the rows stand, but their recordings do not exist, so they run again
    assert main(["sweep", "demo", "--seeds", "1,2", "--set", "duration=0.5", "--inproc", "--out", str(out)]) == 0
    assert "ran 2, skipped 0" in capsys.readouterr().out
    assert len(list((out / "runs").glob("*.mcap"))) == 2
    assert [r["digest"] for r in lines(out / "runs.jsonl")[2:]] == [r["digest"] for r in rows]


# --------------------------------------------------------------------------- the bench


def test_the_bench_runs_both_ways_and_prints_the_ratio(capsys):
    assert main(["bench", "sweep", "--quick"]) == 0
    out = capsys.readouterr().out
    assert "ratio (jobs 1 / jobs 2 --inproc)" in out
    assert re.search(r"every run's digest the same both ways +yes", out)
    assert re.search(r"runs failed +0", out)  # the wall times are printed, never asserted


def test_team_size_is_swept_by_keeping_the_first_robots(tmp_path):
    """``robots.count=N`` keeps the scenario's first N robots (a team-size sweep); more than it
    has, or not a whole number, names the key."""
    from beaconswarm.agents import scenario as sc

    base = sc.load(Path(__file__).parents[3] / "launcher" / "scenarios" / "coverage.toml")
    ids = [r.id for r in base.robots]
    for n in range(1, len(ids) + 1):  # a [coverage] run needs one robot at least
        s = sweep.apply_setting(base, [("robots.count", n)])
        assert [r.id for r in s.robots] == ids[:n] and len(s.beacons) == len(base.beacons)
    with pytest.raises(UsageError, match="needs at least one robot"):  # the loader's own check
        sweep.apply_setting(base, [("robots.count", 0)])
    for bad in (len(ids) + 1, -1, 1.5, True):
        with pytest.raises(UsageError, match="robots.count"):
            sweep.apply_setting(base, [("robots.count", bad)])
