"""The suite's tiers: markers applied by where a test lives, and a guard that keeps them true.

``process``  starts an OS process (a swarm over Zenoh, a router, ``swarm`` as a subprocess, a
             probe interpreter, a sweep's pool);
``slow``     takes more than a few seconds on 2 cores, in one process;
``browser``  drives chromium through playwright;
``netns``    runs across hosts made of network namespaces (skipped without root).

The fast tier for development is ``python -m pytest -m "not process and not slow"``; the README's
test command (what CI runs) runs everything. The tables below name a test module (every test in
it) or one test (``module::name``). A test that starts a process without being marked ``process``
fails, naming itself (:func:`_guard`), so the fast tier stays free of processes as the suite grows.
"""

from __future__ import annotations

import multiprocessing.process
import subprocess
from collections.abc import Iterator
from pathlib import Path

import _posixsubprocess
import pytest

HERE = Path(__file__).resolve().parent

#: Modules (or tests) that start processes. A module is listed whole when a fixture of it starts them.
PROCESS = (
    "e2e/",
    "test_packaging.py",
    "bus/test_channel.py::test_decide_is_the_same_in_another_process",
    "bus/test_cpu.py::test_an_in_process_run_refuses_numpy_imported_before_the_project",
    "bus/test_cpu.py::test_the_opt_out_runs_and_records_numpys_own_kernels",
    "bus/test_cpu.py::test_numpy_pinned_from_the_environment_needs_no_import_order",
    "bus/test_lockstep.py::test_stable_hash_is_the_same_in_another_interpreter",
    "bus/test_session_bus.py::test_every_message_of_a_child_arrives_in_order_and_is_counted",
    "bus/test_session_bus.py::test_liveliness_reports_a_killed_process",
    "bus/test_session_scale.py",
    "launcher/lab/bench/test_coverage.py",
    "launcher/lab/bench/test_localization.py",
    "launcher/lab/bench/test_recorder.py",
    "launcher/lab/test_sweep.py",
    "launcher/test_cli.py::test_help_lists_every_subcommand",
    "launcher/test_cli.py::test_help_imports_nothing_heavy",
    "launcher/test_cli.py::test_version",
    "launcher/test_generator.py::test_run_with_generator_options_records_the_digest_of_new_then_run",
    "launcher/test_host.py",
    "launcher/test_radio_models.py::test_models_over_real_processes_give_the_in_process_digest",
    "launcher/test_testing_plugin.py::test_importing_the_plugin_imports_nothing_heavy",
    "launcher/test_testing_plugin.py::test_one_process_per_agent_records_what_one_process_does",
    "launcher/test_warm.py::test_importing_it_discovers_the_behaviours_builds_the_decoders_and_freezes_the_heap",
    "recordings/test_live.py::test_a_live_run_has_the_digest_of_the_same_run_without_it",
    "recordings/test_recorder_process.py",
    "recordings/test_report.py::test_the_report_opens_in_a_real_browser_with_every_figure",  # chromium
)

#: Tests over ~4 s on 2 cores that start no process (measured with ``--durations=0``); a module
#: is listed whole when a fixture of it is what takes the time.
SLOW = (
    "agents/behaviours/test_carried_deployment.py",
    "agents/behaviours/test_coverage.py",
    "agents/behaviours/test_designer.py",
    "agents/behaviours/test_under_faults.py",
    "launcher/lab/experiments/",
    "agents/coverage/test_adaptive.py::test_adaptive_cells_shrink_at_the_peaks_and_stay_sensable",
    "agents/coverage/test_tradeoff.py::test_w2_zero_is_the_pure_f_ascent_of_the_existing_gradient_step",
    "agents/deployment/test_refine.py::test_frame_covariance_is_the_spread_of_the_refined_network",
    "agents/localization/test_fusion.py::test_least_squares_covariance_matches_monte_carlo_and_beats_one_triplet",
    "agents/localization/test_robustness.py::test_lsq_never_raises_and_is_never_confidently_wrong_in_3000_random_trials",
    "bus/test_access.py::test_a_client_without_the_runs_credentials_cannot_connect",
    "bus/test_session_bus.py::test_malformed_payloads_are_counted_not_raised",
    "bus/test_tls.py::test_routers_link_over_tls_only_with_a_certificate_of_the_same_run",
    "launcher/test_cli.py::test_an_experiment_says_what_it_runs_and_lists_every_figure_it_wrote",
    "launcher/test_generator.py::test_a_thousand_agents",
)

BROWSER = (
    "recordings/test_report.py::test_the_report_opens_in_a_real_browser_with_every_figure",
)

NETNS = (
    "e2e/test_hosts.py",
    "e2e/test_workers.py",
    "launcher/test_netns.py",
)

TIERS = {"process": PROCESS, "slow": SLOW, "browser": BROWSER, "netns": NETNS}


def _listed(nodeid: str, table: tuple[str, ...]) -> bool:
    """Whether ``nodeid`` (relative to tests/, parameters stripped) is in ``table``."""
    test = nodeid.split("[", 1)[0]
    for entry in table:
        if entry.endswith("/") and test.startswith(entry):
            return True
        if "::" in entry and test == entry:
            return True
        if test.split("::", 1)[0] == entry:
            return True
    return False


def _relative(item: pytest.Item) -> str:
    path = Path(str(item.path)).resolve()
    try:
        rel = path.relative_to(HERE).as_posix()
    except ValueError:  # an inline pytest run of a test (pytester): not ours to mark
        return ""
    return rel + item.nodeid[len(item.nodeid.split("::", 1)[0]):]


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        nodeid = _relative(item)
        if not nodeid:
            continue
        for marker, table in TIERS.items():
            if _listed(nodeid, table):
                item.add_marker(marker)


class _Spawns:
    """Counts the processes started in this interpreter: every ``subprocess``, every multiprocessing
    start (spawn, forkserver and fork alike) and the forkserver itself."""

    def __init__(self) -> None:
        self.count = 0
        self._execute_child = subprocess.Popen._execute_child
        self._fork_exec = _posixsubprocess.fork_exec
        self._start = multiprocessing.process.BaseProcess.start

    def install(self) -> None:
        spawns = self

        def execute_child(popen, *args, **kwargs):
            spawns.count += 1
            return spawns._execute_child(popen, *args, **kwargs)

        def fork_exec(*args, **kwargs):  # multiprocessing.util.spawnv_passfds: the forkserver, spawn
            spawns.count += 1
            return spawns._fork_exec(*args, **kwargs)

        def start(process):
            spawns.count += 1
            return spawns._start(process)

        subprocess.Popen._execute_child = execute_child
        _posixsubprocess.fork_exec = fork_exec
        multiprocessing.process.BaseProcess.start = start


_SPAWNS = _Spawns()
_SPAWNS.install()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    before = _SPAWNS.count
    yield
    started = _SPAWNS.count - before
    if started and _relative(item) and item.get_closest_marker("process") is None:
        item.config.stash.setdefault(_UNMARKED, []).append((item.nodeid, started))


_UNMARKED = pytest.StashKey[list]()


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    unmarked = config.stash.get(_UNMARKED, [])
    if unmarked:
        terminalreporter.section("tests that start processes without the process marker (tests/conftest.py PROCESS)")
        for nodeid, n in unmarked:
            terminalreporter.write_line(f"{nodeid}: {n} process(es)")


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if session.config.stash.get(_UNMARKED, []) and exitstatus == 0:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
