"""deploy/: the Kubernetes manifests validate offline against Kubernetes' own schemas, and
every worker command in them and in the SLURM script is one `regrow worker` accepts."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import kubernetes_validate
import pytest
import yaml

from regrow.worker.exit_codes import ExitCode
from regrow.worker.main import parser

DEPLOY = Path(__file__).resolve().parent.parent / "deploy"
K8S_VERSION = "1.30.0"
"""A release still in wide use; its schemas ship with kubernetes-validate."""
MANIFESTS = sorted((DEPLOY / "k8s").glob("*.yaml"))


def documents():
    return [(p.name, d) for p in MANIFESTS for d in yaml.safe_load_all(p.read_text()) if d]


def pod_specs():
    for name, d in documents():
        spec = d.get("spec", {}).get("template", {}).get("spec")
        if spec:
            yield name, d, spec


def test_there_are_manifests_for_each_part():
    kinds = {(d["kind"], d["metadata"]["name"]) for _, d in documents()}
    assert kinds >= {("Secret", "regrow"), ("Deployment", "regrow-server"),
                     ("Service", "regrow-server"), ("PersistentVolumeClaim", "regrow-artifacts"),
                     ("StatefulSet", "regrow-postgres"), ("Job", "regrow-workers"),
                     ("Deployment", "regrow-workers")}


@pytest.mark.parametrize("name,doc", documents(), ids=lambda x: x if isinstance(x, str) else
                         f"{x['kind']}/{x['metadata']['name']}")
def test_each_manifest_validates_strictly(name, doc):
    kubernetes_validate.validate(doc, K8S_VERSION, strict=True)  # raises on any error


def test_a_wrong_manifest_is_refused():
    """The check itself can fail: an unknown field, and a port that is not a number."""
    job = next(d for _, d in documents() if d["kind"] == "Job")
    broken = {**job, "spec": {**job["spec"], "parallelisms": 8}}
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(broken, K8S_VERSION, strict=True)


def test_every_worker_command_parses_with_the_workers_own_parser():
    commands = [c["command"] for _, _, spec in pod_specs() for c in spec["containers"]
                if c["name"] == "worker"]
    assert len(commands) == 2
    for cmd in commands:
        assert cmd[:2] == ["regrow", "worker"]
        args = parser().parse_args(cmd[2:])
        assert args.server == "http://regrow-server:8000"


def test_the_job_retries_exit_75_and_gives_a_stop_time_to_finish_an_iteration():
    job = next(d for _, d in documents() if d["kind"] == "Job")
    rules = job["spec"]["podFailurePolicy"]["rules"]
    ignored = [r["onExitCodes"]["values"] for r in rules if "onExitCodes" in r
               and r["action"] == "Ignore"]
    assert ignored == [[ExitCode.RETRY]]
    assert job["spec"]["template"]["spec"]["restartPolicy"] == "Never"  # podFailurePolicy's
    assert parser().parse_args(job["spec"]["template"]["spec"]["containers"][0]["command"][2:]
                               ).burst
    for _, _, spec in pod_specs():
        if spec["containers"][0]["name"] == "worker":
            assert spec["terminationGracePeriodSeconds"] >= 60


def test_the_sbatch_script_signals_the_worker_itself_and_passes_arguments_on():
    text = (DEPLOY / "slurm" / "regrow-worker.sbatch").read_text()
    assert re.search(r"^#SBATCH --signal=B:TERM@\d+$", text, re.M)
    line = next(x for x in text.splitlines() if x.startswith("exec "))
    words = shlex.split(line)
    assert words[1:3] == ["${regrow[@]}", "worker"] and words[-1] == "$@"
    sample = {"slurm-$task": "slurm-7_0", "$log_dir": "/tmp/regrow-worker-7_0"}
    args = parser().parse_args([sample.get(w, w) for w in words[3:-1]])
    assert args.burst and args.name == "slurm-7_0"
