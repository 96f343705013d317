"""ROS test (real DDS, node processes): every command block of the README's tour, run as it is
written, in order, in a temporary directory (so that no output lands in the repository), as a user
pastes it into one shell.

How a block is read: each line is one command (``\\`` joins lines); a line ending in ``&`` starts a
background job (numbered from 1 in its block, its output in a log); ``kill %1 %2`` stops those jobs
(SIGTERM, or the signal given) and each must exit 0; a comment ``# wait for NODE to log "TEXT"``
waits until that job's log says TEXT; a viewer (``.venv/bin/rerun FILE.rrd``, which needs a display)
is not opened, its file is checked with ``rerun rrd verify`` instead. Every other line must exit 0,
and nothing may log an error or a traceback.
A ``python`` block runs as a script; a number it prints must be the figure its comment quotes. The
ROS parts run the simulator in lockstep, so they end. No job may outlive its block.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from ros_helpers import REPO_ROOT, child_environment, kill_with_stacks, warm_numba_cache

README = REPO_ROOT / "README.md"
COMMAND_TIMEOUT = 300.0  # s for one foreground command on a loaded machine (the paper's runs take ~5 s idle)
WAIT_TIMEOUT = 180.0  # s for a job to log what the tour says it will
STOP_TIMEOUT = 20.0  # s for a stopped job to exit: rerun_viz finishes its .rrd, the recorder closes the bag


def tour_blocks() -> list[tuple[str, str]]:
    """(language, text) of each fenced block between the tour's heading and the next section."""
    text = README.read_text()
    tour = text[text.index("## A five-minute tour") : text.index("\n## ", text.index("## A five-minute tour") + 1)]
    return re.findall(r"^```(\w+)\n(.*?)^```", tour, re.M | re.S)


@dataclass
class Job:
    command: list[str]
    log: Path
    process: subprocess.Popen

    def output(self) -> str:
        return self.log.read_text(errors="replace")


class Shell:
    """Runs the tour's lines in one folder, as a shell would, keeping what each did for the report."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.env = child_environment()
        self.jobs: dict[int, Job] = {}
        self.started = 0  # jobs of every block, for the names of their logs
        self.transcript: list[str] = []
        self.timings: list[tuple[float, str]] = []  # s per line, for the report

    def describe(self) -> str:
        logs = [
            f"--- job {n}: {' '.join(j.command)} (exit {j.process.poll()}) ---\n{j.output()[-3000:]}"
            for n, j in self.jobs.items()
        ]
        return "\n".join(self.transcript[-40:] + logs)

    def run_block(self, language: str, text: str, index: int) -> None:
        if language == "python":
            self.run_python(text, index)
        elif language == "sh":
            for line in self.lines(text):
                self.run_line(line)
            assert not [n for n, j in self.jobs.items() if j.process.poll() is None], (
                f"jobs still running at the end of the block:\n{self.describe()}"
            )
            for job in self.jobs.values():  # what a newcomer reads in the terminal: no error
                assert "[ERROR]" not in job.output() and "Traceback" not in job.output(), self.describe()
            self.jobs = {}
        else:
            raise AssertionError(f"the tour has a {language} block, which this test cannot run")

    @staticmethod
    def lines(text: str) -> list[str]:
        return [line.strip() for line in text.replace("\\\n", " ").splitlines() if line.strip()]

    def run_line(self, line: str) -> None:
        started = time.monotonic()
        self.transcript.append(f"$ {line}")
        try:
            self._run_line(line)
        finally:
            self.timings.append((time.monotonic() - started, line))

    def _run_line(self, line: str) -> None:
        if line.startswith("#"):
            waited = re.match(r'# wait for (\w+) to log "([^"]+)"', line)
            if waited:
                self.wait_for(*waited.groups())
            return
        words = shlex.split(line, comments=True)
        if words[0] == "kill":
            self.kill(words[1:])
        elif words[-1] == "&":
            self.start(words[:-1])
        elif words[0] == ".venv/bin/rerun" and len(words) == 2 and words[1].endswith(".rrd"):
            self.verify_recording(words[1])
        else:
            self.run(words)

    def run(self, words: list[str]) -> str:
        assert words[0].startswith(".venv/bin/"), f"{words}: the tour runs the installation's commands"
        done = subprocess.run(
            words, cwd=self.folder, env=self.env, capture_output=True, text=True, timeout=COMMAND_TIMEOUT
        )
        self.transcript.append(done.stdout[-2000:] + done.stderr[-2000:])
        assert done.returncode == 0, f"{' '.join(words)}: exit {done.returncode}\n{self.describe()}"
        assert "Traceback" not in done.stderr and "[ERROR]" not in done.stderr, f"{' '.join(words)}:\n{done.stderr}"
        return done.stdout

    def start(self, words: list[str]) -> None:
        number = len(self.jobs) + 1
        self.started += 1
        log = self.folder / f".job{self.started:02d}_{Path(words[0]).name}.log"
        with open(log, "w") as output:
            process = subprocess.Popen(words, cwd=self.folder, env=self.env, stdout=output, stderr=subprocess.STDOUT)
        self.jobs[number] = Job(words, log, process)

    def wait_for(self, name: str, text: str) -> None:
        jobs = [
            j for j in self.jobs.values() if any(Path(w).name == name or w.endswith(f"/{name}.py") for w in j.command)
        ]
        assert jobs, f"the tour waits for {name}, which it did not start"
        deadline = time.monotonic() + WAIT_TIMEOUT
        while text not in jobs[0].output():
            assert jobs[0].process.poll() is None, f"{name} exited before logging {text!r}\n{self.describe()}"
            assert time.monotonic() < deadline, f"{name} did not log {text!r} in {WAIT_TIMEOUT:g} s\n{self.describe()}"
            time.sleep(0.1)

    def kill(self, words: list[str]) -> None:
        sig = signal.SIGTERM
        if words and words[0].startswith("-"):
            sig = getattr(signal, "SIG" + words[0].lstrip("-").removeprefix("SIG"))
            words = words[1:]
        jobs = [self.jobs[int(w.lstrip("%"))] for w in words]
        for job in jobs:
            job.process.send_signal(sig)
        for job in jobs:
            try:
                code = job.process.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                code = kill_with_stacks(job.process)
            assert code == 0, f"{' '.join(job.command)}: exit {code} after {sig.name}\n{self.describe()}"

    def verify_recording(self, name: str) -> None:
        assert (self.folder / name).is_file(), f"{name} was not written\n{self.describe()}"
        self.run([".venv/bin/rerun", "rrd", "verify", name])

    def run_python(self, text: str, index: int) -> None:
        script = self.folder / f".tour_block_{index}.py"
        script.write_text(text)
        started = time.monotonic()
        printed = self.run([".venv/bin/python", script.name]).splitlines()
        self.timings.append((time.monotonic() - started, f"python block {index}"))
        quotes = [
            line.split("#", 1)[1] for line in text.splitlines() if line.strip().startswith("print(") and "#" in line
        ]
        assert len(printed) == len(quotes), (printed, quotes)
        for shown, quote in zip(printed, quotes):
            assert_quotes(shown, quote.split(":", 1)[1])

    def close(self) -> None:
        for job in self.jobs.values():
            if job.process.poll() is None:
                kill_with_stacks(job.process)


NUMBER = r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?"


def assert_quotes(printed: str, quote: str) -> None:
    """Each number printed is the figure quoted, to the digits quoted (0 quotes anything below 0.5)."""
    shown, figures = re.findall(NUMBER, printed), re.findall(NUMBER, quote)
    assert len(shown) == len(figures), (printed, quote)
    for value, figure in zip(shown, figures):
        decimals = len(figure.split(".")[1]) if "." in figure else 0
        assert abs(float(value) - float(figure)) <= 0.5 * 10.0**-decimals, (printed, quote)


@pytest.fixture
def shell(tmp_path):
    warm_numba_cache()
    os.symlink(REPO_ROOT / ".venv", tmp_path / ".venv")  # the commands as written: .venv/bin/...
    os.symlink(REPO_ROOT / "examples", tmp_path / "examples")
    shell = Shell(tmp_path)
    yield shell
    shell.close()


def test_every_block_of_the_readme_tour_runs_as_written(shell, tmp_path):
    before = {p.name for p in REPO_ROOT.iterdir()}
    blocks = tour_blocks()
    assert [language for language, _ in blocks].count("sh") >= 4, "the tour's blocks are not where this test looks"
    for index, (language, text) in enumerate(blocks):
        shell.run_block(language, text, index)
    # What the tour says it leaves, where it was run and nowhere else.
    for written in (
        "out/paper/section4_trajectory.csv",
        "forces.csv",
        "run.csv",
        "run.rrd",
        "run_bag/metadata.yaml",
        "run_bag_report",
        "from_bag.rrd",
    ):
        assert (tmp_path / written).exists(), f"the tour did not write {written}"
    assert {p.name for p in REPO_ROOT.iterdir()} == before, "the tour wrote into the repository"
    print("\n".join(f"{seconds:6.1f} s  {line[:100]}" for seconds, line in shell.timings))
