import numpy as np
import pytest
import torch

import regrow  # noqa: F401  before any test module loads MuJoCo: EGL renders headless


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tests run as workers do: one torch thread, so results match across runs."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# The quick loop (`pytest -m "not slow"`, README): everything but these. Chosen from the
# suite's own durations (`pytest --durations=0`): whole modules that start servers,
# browsers, worker fleets or packaging builds, and single tests of 2 s or more.
SLOW_MODULES = {
    "tests/cli/test_cli.py", "tests/cli/test_report.py", "tests/e2e/test_worker_e2e.py",
    "tests/test_packaging.py", "tests/test_readme.py", "tests/test_her.py",
    "tests/test_lanes.py", "tests/web/test_page.py", "tests/api/test_openapi_fuzz.py",
    "tests/e2e/test_worker_signals.py", "tests/e2e/test_slurm.py", "tests/e2e/test_multihost.py",
}
SLOW_TESTS = {
    "test_region_growing_beats_uniform_sampling_on_the_demo_puck",
    "test_region_growing_beats_uniform_sampling_on_the_demo_room_with_ppo_too",
    "test_region_growing_with_adaptive_sigma_learns_the_room",
    "test_baselines_run_and_improve",
    "test_chance_solves_maze_v0_often_and_maze_v1_rarely",
    "test_training_loop_runs_on_both",
    "test_the_value_fit_in_a_process_of_its_own_changes_nothing",
    "test_a_failed_policy_step_still_collects_its_value_fit",
    "test_a_fit_process_that_dies_is_a_clear_error",
    "test_the_fit_process_gives_the_fit_bit_for_bit_and_ends_with_close",
    "test_a_running_worker_loads_no_server_dependencies",
    "test_mcap_merge_of_two_attempts_has_each_iteration_once",
    "test_one_sigterm_ends_a_worker_retrying_an_unreachable_server",
    "test_a_child_is_not_stopped_by_ctrl_c_meant_for_its_caller",
    "test_a_child_replies_raises_what_failed_in_it_and_ends_with_close",
    "test_expired_lease_requeues_with_next_attempt_and_fences_the_stale_one",
    "test_heartbeat_extends_the_lease",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        module = item.nodeid.split("::")[0]
        name = getattr(item, "originalname", item.name)
        if module in SLOW_MODULES or name in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
