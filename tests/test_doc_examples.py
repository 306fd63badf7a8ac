"""Every code block of README.md and docs/*.md runs, or is exempt here with its reason.

How each kind of block is checked:

* ```python: executed with ``exec`` in a fresh namespace, in a temporary working directory,
  exactly as written (no substitutions).
* ```bash, ```sh, ```console and untagged blocks of commands: each line (``$ `` prompts
  stripped, ``\\`` continuations joined, ``#`` comments dropped, ``&&`` chains split) is run
  in order, in one temporary working directory per document, so a later line finds what an
  earlier one wrote (``acas-marl plot results/`` after ``acas-marl evaluate ... --out
  results/``). ``acas-marl ...`` runs through ``acas_marl.cli.main`` in-process and
  ``python experiments/NAME.py ...`` through that script's ``main``; both must return 0.
  Installing and the test suite itself (``pip install ...``, ``pytest``) are not run: see
  ``EXEMPT_COMMANDS``.
* ```yaml: a complete scenario file is loaded with ``load_scenario``; a fragment (no
  ``version:`` key) must parse line by line.
* Blocks that are neither code nor commands (a diagram, sample output) are listed in
  ``EXEMPT_BLOCKS`` with the reason; :func:`test_every_block_is_run_or_exempt` (not slow) fails
  on a block that is neither run nor exempt and on an exemption that no longer matches a block.

Substitutions, the only changes made to what the documents say (all in :func:`_substitute`):

* ``acas-marl train``: ``--steps`` capped at ``TRAIN_STEPS`` (added when absent: the default
  is 2^20 steps), ``--n-envs 1`` (the replication file's 8 environments would collect 8 x 2048
  samples before the budget is checked), ``--eval-freq``, ``--checkpoint-freq`` =
  ``TRAIN_STEPS``, ``--eval-episodes 2`` and ``--no-progress``. The hyperparameter file,
  scenario, seed and run directory stay as written.
* ``acas-marl evaluate``: ``--episodes`` capped at ``EVAL_EPISODES`` (10^4 and more take
  minutes); the default 1,000 of the README's set-up command stays.
* ``python experiments/cooperative_study.py``: ``--episodes`` capped at ``STUDY_EPISODES``.
* Placeholders (``PLACEHOLDERS``): ``runs/<run>`` and ``RUN_DIR`` become the run directory
  that the last ``acas-marl train`` line of the same document wrote; ``DIR`` and ``EVAL_DIR``
  become ``eval``; ``PATH`` and ``PATH|pretrained|baseline`` become ``pretrained``;
  ``RESET_SEED`` becomes ``1000000216`` (the README's render seed).
* Before an ``acas-marl train`` line without ``--out`` the test waits for the clock's next
  second: the default run directory is named to the second, and two capped runs can start
  within one (:func:`_next_second`).
* The working directory holds copies of the repository's ``scenarios/*.yaml`` and
  ``docs/**/*.yaml`` at the same relative paths, so ``--scenario docs/cooperative/...`` and
  ``--hyperparams docs/replication/...`` resolve as they do from the repository root (and
  what the commands write lands in the copy, never in the repository). docs/scenarios.md's
  ``acas-marl scenario validate my.yaml`` validates a ``my.yaml`` holding that page's own
  annotated example.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import re
import shlex
import shutil
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from acas_marl.cli import main as cli_main
from acas_marl.sim.scenario_io import load_scenario

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: Budgets substituted into long commands (see the module docstring).
TRAIN_STEPS = 256
EVAL_EPISODES = 200
STUDY_EPISODES = 20

#: Whole placeholder arguments and what they become; "runs/<run>" and "RUN_DIR" -> last run.
PLACEHOLDERS = {
    "DIR": "eval",
    "EVAL_DIR": "eval",
    "PATH": "pretrained",
    "PATH|pretrained|baseline": "pretrained",
    "RESET_SEED": "1000000216",
}
LAST_RUN = ("RUN_DIR", "runs/<run>")

#: Commands of the documents that this test does not run, with the reason.
EXEMPT_COMMANDS = {
    "pip install torch==2.13.0": "installs torch; the test runs in the installed environment",
    "pip install -e .": "installs the package itself",
    'pip install -e ".[dev]"': "installs the package itself",
    "pytest": "the test suite, which this test is part of",
    "acas-marl evaluate --policy pretrained --episodes 20000 --ray local --workers 2":
        "needs the extra [ray]; tests/test_distributed.py runs --ray local (slow)",
}

#: Blocks that are not code or commands: (document, first line of the block) -> reason.
EXEMPT_BLOCKS = {
    ("docs/architecture.md", "reset(seed) ──> Scenario.sample_encounter(np_random(seed)) ──> "
     "Core.reset(init)"): "a diagram of the data path, not code",
    ("docs/scenarios.md", "my.yaml, line 19: aircraft[1].start.psi.uniform: expected [low, high] "
     "with low <= high, found [245.0, 185.0]"):
        "sample error messages (the loader's messages are tested in test_scenario_errors.py)",
    ("docs/scaling.md", "ray start --head --port 6379                     # on the head node"):
        "needs a Ray cluster of several machines",
    ("docs/scaling.md", "import ray"):
        "needs the extra [rllib] (its own venv); tests/test_rllib.py trains the same config",
    ("docs/scaling.md", "from torchrl.envs.utils import check_env_specs"):
        "needs the extra [torchrl]; tests/test_torchrl.py makes the same checks",
    ("docs/scaling.md", "import torch"):
        "needs the extra [torchrl]; tests/test_torchrl.py steps the same env",
    ("docs/security.md", '[project.entry-points."acas_marl.policies"]'):
        "a package's pyproject.toml (entry points are tested in test_hardening_scenarios.py)",
}

COMMAND_PREFIXES = ("acas-marl ", "python ", "pip ", "pytest")


@dataclasses.dataclass
class Block:
    doc: str  # path relative to the repository root
    line: int  # line of the opening fence
    lang: str
    text: str

    @property
    def first_line(self) -> str:
        return next((s.strip() for s in self.text.splitlines() if s.strip()), "")

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"


def blocks(doc: Path) -> list[Block]:
    """The fenced code blocks of a Markdown file, in order."""
    out: list[Block] = []
    lines = doc.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"^\s*(`{3,}|~{3,})\s*([\w+-]*)\s*$", lines[i])
        if m:
            fence, lang, start = m.group(1), m.group(2).lower(), i + 1
            j = i + 1
            while j < len(lines) and not lines[j].strip().startswith(fence):
                j += 1
            text = textwrap.dedent("\n".join(lines[i + 1 : j]) + "\n")
            out.append(Block(str(doc.relative_to(ROOT)), start, lang, text))
            i = j + 1
        else:
            i += 1
    return out


def command_lines(text: str) -> list[str]:
    """Logical lines of a shell block: prompts stripped, continuations joined, blanks dropped."""
    out: list[str] = []
    pending = ""
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith("$ "):
            line = line[2:]
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line = (pending + line).strip()
        pending = ""
        if line and not line.startswith("#"):
            out.append(line)
    return out


def _split_and(words: list[str]) -> Iterator[list[str]]:
    part: list[str] = []
    for w in words:
        if w == "&&":
            yield part
            part = []
        else:
            part.append(w)
    yield part


def _is_command_block(b: Block) -> bool:
    if b.lang in ("bash", "sh", "shell", "console"):
        return True
    return b.lang == "" and any(
        ln.startswith(COMMAND_PREFIXES) for ln in command_lines(b.text))


def kind(b: Block) -> str:
    """How a block is checked: python, yaml, commands, or exempt."""
    if (b.doc, b.first_line) in EXEMPT_BLOCKS:
        return "exempt"
    if b.lang == "python":
        return "python"
    if b.lang == "yaml":
        return "yaml"
    if _is_command_block(b):
        return "commands"
    return "unknown"


def _is_exempt_command(words: list[str]) -> bool:
    return tuple(words) in {tuple(shlex.split(k)) for k in EXEMPT_COMMANDS}


def _set_option(words: list[str], name: str, value: str | None, cap: int | None = None) -> None:
    """Set ``name`` to ``value`` (or cap its present value at ``cap``), adding it if absent."""
    if name in words:
        k = words.index(name)
        if cap is not None:
            words[k + 1] = str(min(int(words[k + 1]), cap))
        elif value is not None:
            words[k + 1] = value
    elif value is not None:
        words += [name, value]


def _substitute(words: list[str], last_run: str | None) -> list[str]:
    """The documented substitutions (module docstring): budgets and placeholders."""
    out = []
    for w in words:
        if w in LAST_RUN or "runs/<run>" in w:
            assert last_run is not None, f"{w} before any acas-marl train line"
            w = last_run if w in LAST_RUN else w.replace("runs/<run>", last_run)
        out.append(PLACEHOLDERS.get(w, w))
    if out[:2] == ["acas-marl", "train"]:
        if "--steps" in out:
            _set_option(out, "--steps", None, cap=TRAIN_STEPS)
        else:
            out += ["--steps", str(TRAIN_STEPS)]
        for name, value in (("--n-envs", "1"), ("--eval-freq", str(TRAIN_STEPS)),
                            ("--checkpoint-freq", str(TRAIN_STEPS)), ("--eval-episodes", "2")):
            _set_option(out, name, value)
        if "--no-progress" not in out:
            out.append("--no-progress")
    elif out[:2] == ["acas-marl", "evaluate"]:
        _set_option(out, "--episodes", None, cap=EVAL_EPISODES)
    elif out[:1] == ["python"] and out[1:2] == ["experiments/cooperative_study.py"]:
        _set_option(out, "--episodes", None, cap=STUDY_EPISODES)
    return out


def _load_experiment(path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(f"doc_experiments.{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _prepare(workdir: Path) -> None:
    """Copies of the repository's YAML files at their relative paths; my.yaml for scenarios.md."""
    for pattern in ("scenarios/*.yaml", "docs/**/*.yaml"):
        for src in ROOT.glob(pattern):
            dst = workdir / src.relative_to(ROOT)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
    # my.yaml is the format's annotated example, the first complete scenario of scenarios.md
    # (later ones, e.g. the manoeuvres' example, are loaded by the yaml blocks' own check)
    annotated = [b for b in blocks(ROOT / "docs/scenarios.md")
                 if b.lang == "yaml" and re.search(r"^version:", b.text, re.M)]
    assert annotated, "docs/scenarios.md has no complete scenario example for my.yaml"
    (workdir / "my.yaml").write_text(annotated[0].text, encoding="utf-8")


def _next_second() -> None:
    """Wait for the clock's next second: the default run directory runs/<scenario>-<time>-s<seed>
    has a resolution of one second, and the capped runs are shorter than that, so two of them
    started within one second would ask for the same directory."""
    start = int(time.time())
    while int(time.time()) == start:
        time.sleep(0.05)


class Runner:
    """Runs the blocks of one document in order, in one working directory."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self.last_run: str | None = None
        self.ran: list[str] = []

    def run(self, b: Block) -> None:
        k = kind(b)
        if k == "python":
            namespace: dict[str, Any] = {"__name__": "__doc_example__"}
            exec(compile(b.text, b.where, "exec"), namespace)
        elif k == "yaml":
            self._yaml(b)
        elif k == "commands":
            for line in command_lines(b.text):
                for words in _split_and(shlex.split(line, comments=True)):
                    self._command(b, words)
        elif k == "unknown":
            raise AssertionError(f"{b.where}: a block that is neither run nor exempt")

    def _yaml(self, b: Block) -> None:
        if re.search(r"^version:", b.text, re.M):
            path = self.workdir / f"doc_example_{b.line}.yaml"
            path.write_text(b.text, encoding="utf-8")
            load_scenario(path)
        else:  # a fragment: alternatives for one key, each line on its own
            for ln in b.text.splitlines():
                if ln.strip():
                    assert isinstance(yaml.safe_load(ln), dict), f"{b.where}: {ln}"

    def _command(self, b: Block, words: list[str]) -> None:
        if _is_exempt_command(words):
            return
        argv = _substitute(words, self.last_run)
        self.ran.append(shlex.join(argv))
        if argv[0] == "acas-marl":
            runs_before = set((self.workdir / "runs").glob("*"))
            if argv[1] == "train" and "--out" not in argv:
                _next_second()
            rc = cli_main(argv[1:])
            assert rc == 0, f"{b.where}: `{shlex.join(argv)}` exited with {rc}"
            if argv[1] == "train":
                if "--out" in argv:
                    self.last_run = argv[argv.index("--out") + 1]
                else:
                    new = set((self.workdir / "runs").glob("*")) - runs_before
                    assert len(new) == 1, f"{b.where}: no new run directory under runs/"
                    self.last_run = str(new.pop().relative_to(self.workdir))
        elif argv[0] == "python" and argv[1].startswith("experiments/"):
            module = _load_experiment(ROOT / argv[1])
            rc = module.main(argv[2:])
            assert rc == 0, f"{b.where}: `{shlex.join(argv)}` exited with {rc}"
        else:
            raise AssertionError(
                f"{b.where}: `{shlex.join(words)}` is neither run by this test nor in "
                "EXEMPT_COMMANDS")


ALL_BLOCKS = [b for doc in DOCS for b in blocks(doc)]


def test_every_block_is_run_or_exempt() -> None:
    unknown = [b.where for b in ALL_BLOCKS if kind(b) == "unknown"]
    assert not unknown, f"blocks neither run nor exempt: {unknown}"
    present = {(b.doc, b.first_line) for b in ALL_BLOCKS}
    stale = [key for key in EXEMPT_BLOCKS if key not in present]
    assert not stale, f"EXEMPT_BLOCKS entries that match no block: {stale}"
    for b in ALL_BLOCKS:
        if kind(b) != "commands":
            continue
        for line in command_lines(b.text):
            for words in _split_and(shlex.split(line, comments=True)):
                runnable = words[:1] == ["acas-marl"] or (
                    words[:1] == ["python"] and words[1].startswith("experiments/"))
                assert runnable or _is_exempt_command(words), (
                    f"{b.where}: `{shlex.join(words)}` is neither run nor exempt")


def test_substitutions() -> None:
    """The substitutions do what the module docstring says, and nothing else."""
    assert _substitute(shlex.split("acas-marl train --seed 0"), None) == shlex.split(
        f"acas-marl train --seed 0 --steps {TRAIN_STEPS} --n-envs 1 --eval-freq {TRAIN_STEPS} "
        f"--checkpoint-freq {TRAIN_STEPS} --eval-episodes 2 --no-progress")
    assert _substitute(shlex.split("acas-marl train --steps 100 --n-envs 8 --no-progress"),
                       None)[:6] == shlex.split("acas-marl train --steps 100 --n-envs 1")
    assert _substitute(shlex.split(
        "acas-marl evaluate --policy runs/<run>/best_model.zip --episodes 10000"), "runs/x") == \
        shlex.split(f"acas-marl evaluate --policy runs/x/best_model.zip --episodes {EVAL_EPISODES}")
    assert _substitute(shlex.split("acas-marl evaluate --policy pretrained"), None) == \
        shlex.split("acas-marl evaluate --policy pretrained")
    assert _substitute(shlex.split("acas-marl plot DIR"), None) == ["acas-marl", "plot", "eval"]


#: The documents with at least one block to run (the others have none, or only exempt ones).
RUN_DOCS = sorted({b.doc for b in ALL_BLOCKS if kind(b) != "exempt"})


@pytest.mark.slow
@pytest.mark.parametrize("doc", RUN_DOCS)
def test_doc_blocks_run(doc: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    doc_blocks = [b for b in ALL_BLOCKS if b.doc == doc]
    _prepare(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    runner = Runner(tmp_path)
    for b in doc_blocks:
        runner.run(b)
    assert os.getcwd() == str(tmp_path)
    print(f"{doc}: ran, after substitution:", *runner.ran, sep="\n  ")
