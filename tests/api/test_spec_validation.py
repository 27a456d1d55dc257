"""Every validation case of the spec, answered by the API as a field-level 422."""

import pytest
from api_helpers import spec


@pytest.mark.parametrize(
    ("patch", "loc", "words"),
    [
        ({"env": "Nope"}, ["body", "env"], "unknown environment"),
        ({"variants": []}, ["body", "variants"], "at least 1"),
        ({"variants": [{"name": "a", "sigma": 0.1}, {"name": "a", "sigma": 0.5}]},
         ["body", "variants"], "unique"),
        ({"curriculum": {"R_min": 0.95}}, ["body", "curriculum"], "R_min"),
        ({"curriculum": {"sigma_min": 0.6, "sigma_max": 0.2}}, ["body", "curriculum"],
         "sigma_min"),
        ({"variants": [{"name": "c", "sigma": 1.5}]}, ["body", "variants"], "sigma"),
        ({"variants": [{"name": "c", "sigma": 0.05}]}, ["body", "variants"], "sigma"),
        ({"iterations": 0}, ["body", "iterations"], "greater than or equal to 1"),
        ({"iterations": 100_001}, ["body", "iterations"], "less than or equal"),
        ({"seeds": list(range(65))}, ["body", "seeds"], "at most 64"),
        ({"seeds": [1, 1]}, ["body", "seeds"], "unique"),
        ({"colour": "red"}, ["body", "colour"], "Extra inputs"),
        ({"curriculum": {"R_mni": 0.2}}, ["body", "curriculum", "R_mni"], "Unexpected"),
        ({"variants": [{"name": "u", "sampler": "uniform", "sigma": 0.3}]},
         ["body", "variants"], "takes no sigma"),
        ({"variants": [{"name": "r", "sampler": "region"}]}, ["body", "variants"],
         "needs sigma"),
        ({"iterations": "many"}, ["body", "iterations"], "integer"),
        ({"env_kwargs": {"nope": 1}}, ["body", "env_kwargs", "nope"],
         "not an argument of this task; it takes: damping, dt, epsilon"),
        ({"env": "SparseReacher", "env_kwargs": {"nthread": 0}},
         ["body", "env_kwargs", "nthread"], "greater than or equal to 1"),
        ({"env": "SparseReacher", "env_kwargs": {"nthread": "2"}},
         ["body", "env_kwargs", "nthread"], "valid integer"),
        ({"env": "SparseReacher", "env_kwargs": {"epsilon": -0.01}},
         ["body", "env_kwargs", "epsilon"], "greater than 0"),
        # strict types: a boolean is a boolean, a number a number (core/envs/arguments.py)
        ({"env": "PointMaze_Medium", "env_kwargs": {"warmstart": "yes"}},
         ["body", "env_kwargs", "warmstart"], "valid boolean (got 'yes')"),
        ({"env_kwargs": {"epsilon": "0.1"}}, ["body", "env_kwargs", "epsilon"],
         "valid number"),
        ({"env_kwargs": {"epsilon": 1e308}}, ["body", "env_kwargs", "epsilon"],
         "is not smaller than its goal space's extent 2.7"),
        ({"env_kwargs": {"seed_position": [0.5]}}, ["body", "env_kwargs", "seed_position"],
         "seed_position[1]: Field required (got [0.5])"),
        ({"env": "PointRoom", "env_kwargs": {"walls": [[-1, -1, 0, 0]]}},
         ["body", "env_kwargs"], "not in free space"),
        ({"trpo": {"max_kl": -1}}, ["body", "trpo", "max_kl"], "greater than 0"),
        # sizes a worker could not hold (issue D6)
        ({"rollout": {"batch_size": 10**30}}, ["body", "rollout", "batch_size"],
         "less than or equal to 1000000"),
        ({"eval": {"n_pairs": 10**12}}, ["body", "eval", "n_pairs"], "less than or equal"),
        ({"policy": {"hidden": [10**9]}}, ["body", "policy", "hidden", 0], "less than or equal"),
        ({"policy": {"hidden": [64] * 9}}, ["body", "policy", "hidden"], "at most 8"),
        ({"policy": {"hidden": []}}, ["body", "policy", "hidden"], "at least 1"),
        ({"policy": {"activation": "elu"}}, ["body", "policy", "activation"], "'tanh' or 'relu'"),
        ({"trpo": {"hidden": [8]}, "policy": {"hidden": [8]}}, ["body"], "give it once"),
        ({"iterations": True}, ["body", "iterations"], "integer"),
        # trainers by registered name (core/trainers.py), their settings by their models
        ({"learner": "sb3_dqn"}, ["body", "learner"],
         "unknown trainer 'sb3_dqn'; registered here: ppo, sb3_ppo, sb3_sac_her, trpo"),
        ({"learner": "my_pkg.mod:Trainer"}, ["body", "learner"], "pattern"),
        ({"learner": "sb3_ppo", "trainer": {"n_steps": 0}}, ["body", "trainer", "n_steps"],
         "sb3_ppo: Input should be greater than or equal to 1"),
        ({"learner": "sb3_ppo", "trainer": {"n_stepz": 10}}, ["body", "trainer", "n_stepz"],
         "Extra inputs"),
        ({"learner": "sb3_ppo", "trainer": {"n_steps": 10, "n_envs": 1, "batch_size": 64}},
         ["body", "trainer"], "larger than a rollout"),
        ({"trainer": {"n_steps": 10}}, ["body", "trainer", "n_steps"], "trpo: Extra inputs"),
        ({"variants": [{"name": "a", "sigma": "adaptive",
                        "overrides": {"learner": "nope"}}]}, ["body", "variants"],
         "unknown trainer 'nope'"),
    ],
)
def test_invalid_spec_gets_a_field_level_422(client, patch, loc, words):
    r = client.post("/api/v1/experiments", json=spec(**patch))
    assert r.status_code == 422, r.text
    errors = r.json()["detail"]
    assert any(e["loc"] == loc and words in e["msg"] for e in errors), errors


def test_malformed_json_and_wrong_types_are_422_not_500(client):
    r = client.post("/api/v1/experiments", content=b"{not json",
                    headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["detail"][0]["type"] == "json_invalid"
    r = client.post("/api/v1/experiments", json=[1, 2, 3])
    assert r.status_code == 422


def test_valid_spec_with_overrides_round_trips(client):
    r = client.post("/api/v1/experiments", json=spec(
        curriculum={"K": 3, "N_new": 50}, policy={"hidden": [32, 32]},
        variants=[{"name": "adaptive", "sigma": "adaptive", "sigma_init": 0.5}]))
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["spec"]["curriculum"]["K"] == 3 and body["spec"]["policy"]["hidden"] == [32, 32]
    from regrow.core.spec import ExperimentSpec
    cfg = ExperimentSpec.model_validate(body["spec"]).train_config("adaptive")
    assert cfg.variant.adaptive and cfg.variant.sigma == 0.5 and cfg.curriculum.N_new == 50


@pytest.mark.parametrize("field", ["curriculum.k_sigma", "curriculum.delta_sigma_max",
                                   "trpo.max_kl", "rollout.step_penalty"])
@pytest.mark.parametrize("number", ["1e999", "Infinity", "-Infinity", "NaN"])
def test_a_non_finite_number_is_a_422_not_a_stored_spec(make_client, db_url, field, number):
    """JSON's 1e999 parses as infinity (and Python's json takes Infinity and NaN): such a
    spec was answered 201 and then blocked the queue (issue D1)."""
    import json
    client = make_client(db_url)
    group, name = field.split(".")
    body = json.dumps(spec()).replace('"iterations": 5', f'"{group}": {{"{name}": {number}}}, '
                                      '"iterations": 5')
    r = client.post("/api/v1/experiments", content=body,
                    headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert any(e["loc"][:3] == ["body", group, name] for e in r.json()["detail"]), r.text
    assert client.get("/api/v1/experiments").json()["total"] == 0


def test_the_openapi_schema_shows_the_overridable_fields_with_their_bounds(make_client,
                                                                        sqlite_url):
    schema = make_client(sqlite_url).get("/openapi.json").json()["components"]["schemas"]
    variant = schema["VariantSpec"]["properties"]["overrides"]
    assert variant["$ref"].endswith("/Overrides")
    sections = schema["Overrides"]["properties"]
    assert set(sections) == {"learner", "curriculum", "policy", "value", "trpo", "ppo",
                             "rollout"}
    r_pref = next(s for s in schema["CurriculumConfigOverride"]["properties"]["R_pref"]["anyOf"]
                  if s.get("type") == "number")
    assert (r_pref["minimum"], r_pref["maximum"]) == (0.0, 1.0)
    assert "eval" not in sections and "env" not in sections


def test_an_override_is_answered_at_its_field_over_http(make_client, sqlite_url):
    body = {"name": "x", "env": "PointRoom", "iterations": 3, "variants": [
        {"name": "u", "sampler": "uniform"},
        {"name": "a", "sigma": "adaptive", "overrides": {"curriculum": {"R_pref": 2}}}]}
    r = make_client(sqlite_url).post("/api/v1/experiments", json=body)
    assert r.status_code == 422
    locs = [e["loc"] for e in r.json()["detail"]]
    assert ["body", "variants", 1, "overrides", "curriculum", "R_pref"] in locs
    body["variants"][1]["overrides"] = {"eval": {"n_pairs": 5}}
    r = make_client(sqlite_url).post("/api/v1/experiments", json=body)
    assert r.status_code == 422 and "eval is shared by every variant" in r.text and "'a'" in r.text


@pytest.fixture
def plugin(tmp_path):
    from plugins import installed
    with installed(tmp_path / "site") as root:
        yield root


def test_the_server_takes_a_task_a_package_registered(client, plugin):
    r = client.post("/api/v1/experiments", json=spec(env="fake-room"))
    assert r.status_code == 201, r.text
    assert r.json()["env"] == "fake-room"
    schema = client.get("/openapi.json").json()["components"]["schemas"]["ExperimentSpec"]
    assert "fake-room" in schema["properties"]["env"]["enum"]


def test_an_unknown_name_is_a_422_listing_the_names_registered_on_the_server(client, plugin):
    r = client.post("/api/v1/experiments", json=spec(env="my-task"))
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["body", "env"]
    assert "unknown environment 'my-task'" in error["msg"]
    assert "fake-room" in error["msg"] and "PointMaze_Medium" in error["msg"]


def test_a_broken_plugin_is_a_422_with_its_name_and_error(client, plugin):
    r = client.post("/api/v1/experiments", json=spec(env="broken-task"))
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["body", "env"]
    assert "broken-task" in error["msg"] and "regrow-fake-plugin 1.2" in error["msg"]
    assert "the plugin's own error" in error["msg"]
    assert client.get("/api/v1/experiments").json()["total"] == 0


@pytest.mark.parametrize("env", ["regrow_side_effect:make", "regrow_side_effect",
                                 "regrow_side_effect.make", "os:system", "../regrow_side_effect",
                                 "regrow.core.envs.point_room:PointRoom"])
def test_a_spec_cannot_make_the_server_import_a_module(client, plugin, env):
    """The side-effect module lies on the server's path; a spec naming it (as a module, an
    import path, a file) is refused, and the module is never imported."""
    import sys
    r = client.post("/api/v1/experiments", json=spec(env=env))
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["body", "env"]
    assert "regrow_side_effect" not in sys.modules
    assert not (plugin / "IMPORTED").exists()


def test_checking_a_trainer_imports_neither_torch_nor_the_trainer():
    """A spec naming an SB3 trainer, good and bad, is checked by the settings model in
    regrow.sb3's info module alone."""
    import subprocess
    import sys
    code = """
import sys
from regrow.core.spec import EnvProblem, ExperimentSpec
base = {"name": "x", "env": "PointRoom", "iterations": 2, "learner": "sb3_sac_her",
        "variants": [{"name": "u", "sampler": "uniform"}]}
ExperimentSpec.model_validate({**base, "trainer": {"batch_size": 64}}).check_trainer()
try:
    ExperimentSpec.model_validate({**base, "trainer": {"tau": 2}}).check_trainer()
except EnvProblem as e:
    assert e.field == "trainer.tau", e.field
else:
    raise SystemExit("a bad setting passed")
heavy = [m for m in ("torch", "stable_baselines3", "regrow.sb3.trainer") if m in sys.modules]
assert not heavy, heavy
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr
