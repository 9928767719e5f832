"""The cluster recipes in docs/cluster parse and name only real plf-eval commands and flags,
with the same shard count everywhere they state it."""

from __future__ import annotations

import re
import shlex
import subprocess

import pytest

from conftest import REPO, plf_eval_binary

yaml = pytest.importorskip("yaml", reason="PyYAML comes with Dask (tools/test installs it)")

DOCS = REPO / "docs" / "cluster"


def help_flags(command: str) -> set:
    out = subprocess.run([str(plf_eval_binary()), command, "--help"], capture_output=True, text=True, check=True).stdout
    return set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*|-[a-zA-Z])\b", out))


def check_command_line(line: str) -> tuple:
    """The plf-eval subcommand of a shell line and its flags, each checked against --help."""
    words = shlex.split(line)
    at = words.index("plf-eval")
    command, rest = words[at + 1], words[at + 2 :]
    known = help_flags(command)
    flags = [w.split("=", 1)[0] for w in rest if w.startswith("-") and not re.match(r"^-?\d", w)]
    unknown = [f for f in flags if f not in known]
    assert not unknown, f"plf-eval {command}: {unknown} not in its --help"
    return command, rest


def shard_count(rest: list) -> int:
    value = rest[rest.index("--shard") + 1]
    return int(value.rsplit("/", 1)[1])


def test_the_kubernetes_jobs_parse_and_name_real_flags():
    docs = list(yaml.safe_load_all((DOCS / "kubernetes-indexed-job.yaml").read_text()))
    assert [d["kind"] for d in docs] == ["Job", "Job"]
    shards, merge = docs
    assert shards["spec"]["completionMode"] == "Indexed"
    (c,) = shards["spec"]["template"]["spec"]["containers"]
    command, rest = check_command_line(" ".join(c["args"]))
    assert command == "encode" and "${JOB_COMPLETION_INDEX}/16" in rest
    assert shard_count(rest) == shards["spec"]["completions"] == shards["spec"]["parallelism"]
    (m,) = merge["spec"]["template"]["spec"]["containers"]
    assert check_command_line(" ".join(m["args"]))[0] == "merge"


def test_the_slurm_scripts_parse_and_name_real_flags():
    text = (DOCS / "slurm-shards.sbatch").read_text()
    for script in ("slurm-shards.sbatch", "slurm-merge.sbatch"):
        subprocess.run(["bash", "-n", str(DOCS / script)], check=True)
    # The encode line, with its continuation lines joined.
    line = re.sub(r"\\\n\s*", " ", text[text.index("plf-eval encode") :]).split("\n")[0]
    command, rest = check_command_line(line)
    assert command == "encode" and "${SLURM_ARRAY_TASK_ID}/${SHARDS}" in rest
    lo, hi = map(int, re.search(r"#SBATCH --array=(\d+)-(\d+)", text).groups())
    assert (lo, hi + 1) == (0, int(re.search(r"^SHARDS=(\d+)$", text, re.M).group(1)))
    merge = (DOCS / "slurm-merge.sbatch").read_text()
    assert check_command_line(merge[merge.index("plf-eval merge") :].split("\n")[0])[0] == "merge"
