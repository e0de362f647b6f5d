"""Runtime safety: non-finite actions, IK solutions and observations never reach a joint command,
and evaluation results name the head they belong to and refuse meaningless counts."""

from __future__ import annotations

import json
import logging
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import template_kinematics
from typer.testing import CliRunner

from uniact_adapt.errors import NonFiniteActionError, NonFiniteObservationError, UniactError
from uniact_adapt.evaluation import evaluate
from uniact_adapt.interfaces import InterfaceExecutor, RobotInterface, SafetyEnvelope
from uniact_adapt.interfaces.rotations import matrix_to_6d
from uniact_adapt.policy import Policy
from uniact_adapt.robot.kinematics import IKResult
from uniact_adapt.training.trainer import TrainConfig, train_head

SINGLE_ARM = ["abs_joint", "rel_joint", "abs_eef", "rel_eef"]


def small_action(interface: RobotInterface, kinematics, q: np.ndarray, gripper: float) -> np.ndarray:
    """A reachable action 0.02 rad past `q` on every joint, in the interface's layout."""
    return interface.relabel(kinematics, (q + 0.02)[None], np.array([[gripper] * len(interface.spec.arms)]), q)[0]


def commands_of(executor: InterfaceExecutor, actions) -> list:
    return [executor.step(a) for a in actions]


@pytest.mark.parametrize("name", SINGLE_ARM)
@pytest.mark.parametrize("bad_dimension", ["first", "gripper"])
def test_a_non_finite_action_is_refused_and_leaves_no_trace(airbot, name, bad_dimension, caplog):
    interface = RobotInterface(name, airbot.spec)
    home = np.asarray(airbot.spec.arms[0].home)
    first = small_action(interface, airbot, home, 0.3)
    after = small_action(interface, airbot, home + 0.02, 0.7)
    bad = first.copy()
    bad[0 if bad_dimension == "first" else interface.gripper_indices[0]] = np.nan
    infinite = first.copy()
    infinite[-1] = np.inf

    with caplog.at_level(logging.WARNING, logger="uniact_adapt.interfaces.robot_interface"):
        commands = commands_of(InterfaceExecutor(interface, airbot, home), [first, bad, infinite, after])
    expected = commands_of(InterfaceExecutor(interface, airbot, home), [first, after])

    for held in commands[1:3]:  # the last safe command, q and gripper
        np.testing.assert_array_equal(held.q, expected[0].q)
        np.testing.assert_array_equal(held.gripper, expected[0].gripper)
    # The next finite action acts exactly as if the refused ones never came.
    np.testing.assert_array_equal(commands[3].q, expected[1].q)
    np.testing.assert_array_equal(commands[3].gripper, expected[1].gripper)
    assert [(c.refused, c.clamped) for c in commands] == [(False, False), (True, False), (True, False), (False, False)]
    refusals = [r for r in caplog.records if "not finite" in r.getMessage()]
    assert len(refusals) == 1 and "holding the last safe command" in refusals[0].getMessage()  # once per executor


def test_a_refused_first_action_holds_the_start_command(airbot_bimanual):
    interface = RobotInterface("bimanual_abs_joint", airbot_bimanual.spec)
    start = np.concatenate([arm.home for arm in airbot_bimanual.spec.arms])
    executor = InterfaceExecutor(interface, airbot_bimanual, start, gripper_start=np.array([0.2, 0.9]))
    action = np.concatenate([start, [1.0, 1.0]])
    action[interface.gripper_indices[1]] = np.nan  # one arm's gripper: the whole action is refused
    held = executor.step(action)
    assert held.refused
    np.testing.assert_array_equal(held.q, start)
    np.testing.assert_array_equal(held.gripper, [0.2, 0.9])


def test_strict_executor_raises_and_keeps_its_state(airbot):
    interface = RobotInterface("rel_joint", airbot.spec)
    home = np.asarray(airbot.spec.arms[0].home)
    strict = InterfaceExecutor(interface, airbot, home, strict=True)
    step = np.full(7, 0.01)
    strict.step(step)
    with pytest.raises(NonFiniteActionError, match=r"rel_joint action is not finite \(d_joint3=nan\)"):
        strict.step(np.array([0.01, 0.01, np.nan, 0.01, 0.01, 0.01, 1.0]))
    np.testing.assert_array_equal(strict.step(step).q, commands_of(InterfaceExecutor(interface, airbot, home), [step, step])[1].q)


def test_ik_returning_non_finite_joints_is_refused(monkeypatch):
    kinematics = template_kinematics("airbot")  # its own instance: the IK is replaced below
    arm = kinematics.arms[0]
    home = np.asarray(kinematics.spec.arms[0].home)
    monkeypatch.setattr(arm, "ik", lambda *args, **kwargs: IKResult(np.full(len(home), np.nan), True, 0.0, 0.0, 1))
    executor = InterfaceExecutor(RobotInterface("abs_eef", kinematics.spec), kinematics, home)
    position, rotation = arm.fk(home)
    command = executor.step(np.concatenate([position, matrix_to_6d(rotation), [0.5]]))
    np.testing.assert_array_equal(command.q, home)
    np.testing.assert_array_equal(executor.q_commanded, home)
    np.testing.assert_array_equal(command.gripper, [1.0])  # open: the opening in force before
    assert command.refused


def test_safety_envelope_refuses_non_finite_targets(airbot):
    envelope = SafetyEnvelope(airbot.spec)
    home = np.asarray(airbot.spec.arms[0].home)
    target = home.copy()
    target[4] = -np.inf
    with pytest.raises(NonFiniteActionError, match="joint target is not finite"):
        envelope.clamp(target, home)
    with pytest.raises(NonFiniteActionError, match="gripper opening is not finite"):
        envelope.clamp_gripper(np.array([np.nan]))
    np.testing.assert_array_equal(envelope.clamp_gripper(np.array([-0.5, 1.5])), [0.0, 1.0])


class ScriptedPolicy:
    """A stand-in policy: `act` returns `actions(step)`, renders no camera."""

    def __init__(self, workspace, actions, **identity):
        self.workspace = workspace
        self.metadata = SimpleNamespace(head=SimpleNamespace(cameras=[]), extractor=identity.pop("extractor", None))
        self.execution_settings = {"execution": "replan"}
        self.latencies_ms = []
        self.actions = actions
        self.__dict__.update(identity)

    def reset(self):
        self.step = 0

    def act(self, observation):
        self.step += 1
        return self.actions(self.step - 1)


def test_evaluation_counts_refused_steps_per_episode_and_in_total(airbot_workspace, tmp_path, caplog):
    home = np.asarray(airbot_workspace.robot.arms[0].home)
    nan_steps = {1, 3}
    policy = ScriptedPolicy(airbot_workspace, lambda step: np.full(7, np.nan) if step in nan_steps else np.append(home, 1.0))
    with caplog.at_level(logging.WARNING, logger="uniact_adapt.interfaces.robot_interface"):
        report = evaluate(policy, episodes=2, max_steps=5, out=tmp_path, progress=False)
    assert [e.refused_steps for e in report.per_episode] == [2, 2] and report.refused_steps == 4
    stored = json.loads((tmp_path / "eval-stack_cube-easy-seed100000.json").read_text())  # a stand-in has no head name
    assert [e["refused_steps"] for e in stored["per_episode"]] == [2, 2] and stored["refused_steps"] == 4
    assert stored["head_name"] is None and stored["extractor"] is None
    assert len([r for r in caplog.records if "holding the last safe command" in r.getMessage()]) == 2  # once per episode


def test_results_of_two_heads_in_one_folder_are_kept_apart_and_name_the_head(airbot_workspace, tmp_path):
    hold = lambda step: np.append(airbot_workspace.robot.arms[0].home, 1.0)  # noqa: E731
    stored = {}
    for name in ("first_head", "second_head"):
        extractor = SimpleNamespace(name="uniact-mini-random", weights_sha256=name[0] * 64)
        policy = ScriptedPolicy(airbot_workspace, hold, head_name=name, head_folder=tmp_path / "heads", extractor=extractor)
        report = evaluate(policy, episodes=1, max_steps=2, out=tmp_path / "heads", progress=False)
        assert report.results_file == str(tmp_path / "heads" / f"eval-{name}-stack_cube-easy-seed100000.json")
        stored[name] = json.loads(open(report.results_file).read())
    assert stored["first_head"]["head_name"] == "first_head" and stored["second_head"]["head_name"] == "second_head"
    assert stored["first_head"]["head_folder"] == str(tmp_path / "heads")
    assert stored["first_head"]["extractor"] == "uniact-mini-random"
    assert stored["first_head"]["extractor_weights_sha256"] == "f" * 64 and stored["second_head"]["extractor_weights_sha256"] == "s" * 64


@pytest.mark.parametrize(
    "counts, message",
    [
        ({"episodes": 0}, "episodes must be at least 1, got 0"),
        ({"episodes": -1}, "episodes must be at least 1, got -1"),
        ({"videos": -1}, "videos must be at least 0, got -1"),
        ({"max_steps": 0}, "max_steps must be at least 1, got 0"),
        ({"seed": -3}, "seed must be at least 0, got -3"),
    ],
)
def test_evaluate_refuses_meaningless_counts_and_writes_nothing(airbot_workspace, tmp_path, counts, message):
    policy = ScriptedPolicy(airbot_workspace, lambda step: np.zeros(7))
    with pytest.raises(UniactError, match=message):
        evaluate(policy, **{"episodes": 1, **counts}, out=tmp_path / "eval", progress=False)
    assert not (tmp_path / "eval").exists()


@pytest.mark.parametrize(
    "option", [["--episodes", "0"], ["--episodes", "-1"], ["--video", "-1"], ["--seed", "-1"], ["--open-loop-steps", "0"]]
)
def test_eval_command_refuses_meaningless_counts(airbot_workspace, tmp_path, option):
    from uniact_adapt_cli.main import app

    result = CliRunner().invoke(app, ["eval", str(airbot_workspace.root), "--head", str(tmp_path / "heads"), *option])
    assert result.exit_code == 2 and "Invalid value" in result.output and option[0] in result.output
    assert not any(tmp_path.glob("**/eval-*.json"))


@pytest.fixture(scope="module")
def policy_workspace(demo_dataset, random_extractor, tmp_path_factory):
    """A tiny trained head of `new-robot airbot`'s default layout: proprio, 16-step chunks."""
    from uniact_adapt.scaffold import new_robot
    from uniact_adapt.workspace import load_workspace

    root = tmp_path_factory.mktemp("safety")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("UNIACT_ADAPT_CACHE", str(root / "feature-cache"))  # never the user's cache
        workspace = load_workspace(new_robot("airbot", out=root / "airbot"))
        train_head(workspace, demo_dataset, root / "heads", random_extractor, TrainConfig(steps=2, batch_size=4), progress=False)
    return workspace, root / "heads"


def observation(workspace, proprio=None):
    images = {c.name: np.zeros((c.height, c.width, 3), dtype=np.uint8) for c in workspace.robot.cameras}
    return {"images": images, "proprio": np.zeros(7) if proprio is None else proprio, "instruction": "stack the small cube on the cuboid"}


def test_policy_load_records_the_head_it_loaded(policy_workspace):
    workspace, heads = policy_workspace
    policy = Policy.load(workspace, heads)
    assert (policy.head_name, policy.head_folder) == ("airbot_abs_joint", heads)


def test_non_finite_observations_are_refused_naming_the_input(policy_workspace):
    workspace, heads = policy_workspace
    policy = Policy.load(workspace, heads)
    assert policy.metadata.inputs.proprio_dim == 7
    with pytest.raises(NonFiniteObservationError, match=r"proprio is not finite at index 2, 5 \(\[nan, inf\]\)"):
        policy.act(observation(workspace, np.array([0, 0, np.nan, 0, 0, np.inf, 1.0])))
    camera = policy.metadata.head.cameras[-1]
    bad = observation(workspace)
    bad["images"][camera] = np.full(bad["images"][camera].shape, np.nan, dtype=np.float32)
    with pytest.raises(NonFiniteObservationError, match=f"image from camera '{camera}' has non-finite pixel values"):
        policy.predict_chunk(bad)


def scripted_outputs(policy, chunks) -> None:
    """Replace the head's de-normalized outputs by `chunks`, in turn: predict_chunk runs for real."""
    outputs = iter(chunks)
    policy.normalizer.denormalize_actions = lambda normalized: next(outputs)


def chunk(policy, value: float) -> np.ndarray:
    return np.full((policy.chunk_length, len(policy.action_names)), value)


def test_ensembling_never_keeps_a_non_finite_prediction(policy_workspace, caplog):
    workspace, heads = policy_workspace
    policy = Policy.load(workspace, heads, execution="ensemble", ensemble_decay=0.0)
    scripted_outputs(policy, [chunk(policy, 1.0), chunk(policy, np.nan), chunk(policy, 3.0)])
    with caplog.at_level(logging.WARNING, logger="uniact_adapt.policy"):
        actions = [policy.act(observation(workspace))[0] for _ in range(3)]
    assert actions == [1.0, 1.0, 2.0]  # step 1 from the first chunk alone; step 2 the mean of 1 and 3
    assert ["non-finite actions at step 1" in r.getMessage() for r in caplog.records] == [True]


def test_open_loop_predicts_again_after_a_non_finite_chunk(policy_workspace):
    workspace, heads = policy_workspace
    policy = Policy.load(workspace, heads, execution="open_loop", open_loop_steps=2)
    scripted_outputs(policy, [chunk(policy, 1.0), chunk(policy, np.nan), chunk(policy, 3.0)])
    actions = [policy.act(observation(workspace)) for _ in range(4)]
    assert [a[0] for a in actions[:2]] == [1.0, 1.0]
    assert np.isnan(actions[2]).all()  # refused below: the envelope holds, the chunk is dropped
    assert actions[3][0] == 3.0


def test_a_non_finite_replanned_action_is_logged_and_held_by_the_executor(policy_workspace, airbot, caplog):
    workspace, heads = policy_workspace
    policy = Policy.load(workspace, heads, execution="replan")
    home = np.asarray(airbot.spec.arms[0].home)
    scripted_outputs(policy, [chunk(policy, np.nan)])
    with caplog.at_level(logging.WARNING, logger="uniact_adapt.policy"):
        action = policy.act(observation(workspace))
    assert np.isnan(action).all() and ["non-finite actions at step 0" in r.getMessage() for r in caplog.records] == [True]
    command = InterfaceExecutor(RobotInterface("abs_joint", airbot.spec), airbot, home).step(action)
    np.testing.assert_array_equal(command.q, home)
    assert command.refused
    with pytest.raises(UniactError, match="open-loop steps must be at least 1, got 0"):
        Policy.load(workspace, heads, execution="open_loop", open_loop_steps=0)
