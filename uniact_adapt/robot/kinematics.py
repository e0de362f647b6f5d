"""Forward and inverse kinematics of a robot spec's arms, with Pinocchio.

The Pinocchio model is built once per robot and shared; every `ArmKinematics` owns its own
`pin.Data` buffers (not thread-safe: one instance per thread or process).

Poses are expressed in the arm's `base_frame`. IK is damped least squares (Levenberg-style),
warm-started from the caller's joint vector (the last commanded one, to stay on the same branch
of a 6-DoF arm), with a small null-space pull toward home for redundant arms.

Arms with fewer than six joints cannot meet every pose. Their IK weighs the error: position 1,
tilt of the approach axis (TCP z) `TILT_WEIGHT`, turn about it (yaw) `YAW_WEIGHT`, so it meets
the position exactly, the approach axis as well as the arm allows and the yaw last (free when
the arm cannot hold it). It converges when the position is met and the weighted error stops
shrinking; `rotation_error` then reports what was left.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from uniact_adapt.robot.spec import ArmSpec, RobotSpec

# Error weights of the IK of arms with fewer than six joints (see the module docstring).
TILT_WEIGHT = 0.3
YAW_WEIGHT = 0.03
# A step smaller than this (rad) ends the IK of such an arm: the best it can do.
STATIONARY_STEP = 1e-7
SECONDARY_DAMPING = 1e-3
MAX_STEP = 0.3  # rad (norm of one step): keeps the iteration on the branch it started on


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray
    converged: bool
    position_error: float  # metres
    rotation_error: float  # radians
    iterations: int


def frame_id(model: pin.Model, name: str) -> int:
    """A frame by name, preferring the link when a joint has the same name (common in URDFs)."""
    if model.existFrame(name, pin.FrameType.BODY):
        return model.getFrameId(name, pin.FrameType.BODY)
    return model.getFrameId(name)


def rest_configuration(model: pin.Model, spec: RobotSpec) -> np.ndarray:
    """The model's configuration with every joint at the spec's `rest_posture` (0 where it names
    none): what the arms' own joints are set on top of."""
    q = pin.neutral(model)
    for name, value in spec.rest_posture.items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    return q


class ArmKinematics:
    def __init__(self, model: pin.Model, arm: ArmSpec, rest: np.ndarray | None = None):
        self.arm = arm
        self.model = model
        self.data = model.createData()
        self._q_full = pin.neutral(model) if rest is None else rest.copy()
        self._q_index = np.array([model.joints[model.getJointId(j)].idx_q for j in arm.joints])
        self._v_index = np.array([model.joints[model.getJointId(j)].idx_v for j in arm.joints])
        self._tcp_id = frame_id(model, arm.tcp_frame)
        self._base_id = frame_id(model, arm.base_frame)
        self.lower = np.asarray(arm.lower, dtype=float)
        self.upper = np.asarray(arm.upper, dtype=float)
        self.home = np.asarray(arm.home, dtype=float)

    def _update(self, q: np.ndarray) -> None:
        self._q_full[self._q_index] = q
        pin.forwardKinematics(self.model, self.data, self._q_full)
        pin.updateFramePlacement(self.model, self.data, self._tcp_id)
        pin.updateFramePlacement(self.model, self.data, self._base_id)

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) and rotation matrix (3, 3) in the arm's base frame."""
        self._update(np.asarray(q, dtype=float))
        tcp = self.data.oMf[self._base_id].actInv(self.data.oMf[self._tcp_id])
        return tcp.translation.copy(), tcp.rotation.copy()

    def base_placement(self) -> tuple[np.ndarray, np.ndarray]:
        """Position and rotation of the arm's base frame in the URDF root's frame (fixed: no arm
        joint moves an arm's own base)."""
        self._update(self.home)
        base = self.data.oMf[self._base_id]
        return base.translation.copy(), base.rotation.copy()

    def tcp_lever(self, q: np.ndarray) -> float:
        """How far the TCP moves (m, root mean square) when every arm joint moves by one unit
        (rad, or m for a prismatic joint) in independent random directions, at posture q:
        sqrt of the summed squared columns of the position Jacobian, by finite differences."""
        q = np.asarray(q, dtype=float)
        origin, step = self.fk(q)[0], 1e-6
        columns = [(self.fk(q + step * np.eye(len(q))[j])[0] - origin) / step for j in range(len(q))]
        return float(np.sqrt(sum(float(c @ c) for c in columns)))

    def fk_many(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """FK of a (T, dof) trajectory: positions (T, 3), rotations (T, 3, 3)."""
        poses = [self.fk(row) for row in np.asarray(q, dtype=float)]
        return np.stack([p for p, _ in poses]), np.stack([r for _, r in poses])

    def ik(
        self,
        position: np.ndarray,
        rotation: np.ndarray,
        q_init: np.ndarray,
        *,
        max_iterations: int = 100,
        position_tolerance: float = 1e-6,
        rotation_tolerance: float = 1e-6,
        damping: float = 1e-4,
        nullspace_gain: float = 0.02,
    ) -> IKResult:
        """Joint vector reaching the TCP pose (base frame), clamped to the joint limits.

        Returns the best iterate with `converged=False` when the pose is out of reach. An arm with
        fewer than six joints first tries the whole pose (fast where the arm can make it), then,
        from the best of that, the position first (see the module docstring).
        """
        options = dict(
            max_iterations=max_iterations,
            position_tolerance=position_tolerance,
            rotation_tolerance=rotation_tolerance,
            damping=damping,
            nullspace_gain=nullspace_gain,
        )
        whole = self._solve(position, rotation, q_init, position_first=False, **options)
        if whole.converged or self.arm.dof >= 6:
            return whole
        return self._solve(position, rotation, whole.q, position_first=True, **options)

    def _solve(
        self,
        position,
        rotation,
        q_init,
        *,
        position_first: bool,
        max_iterations: int,
        position_tolerance: float,
        rotation_tolerance: float,
        damping: float,
        nullspace_gain: float,
    ) -> IKResult:
        target = pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position, dtype=float))
        q = np.clip(np.asarray(q_init, dtype=float), self.lower, self.upper)
        best = None
        last_step = np.zeros(self.arm.dof)
        for iteration in range(max_iterations + 1):
            self._update(q)
            base = self.data.oMf[self._base_id]
            current = base.actInv(self.data.oMf[self._tcp_id])
            position_error = target.translation - current.translation
            # Orientation error as a rotation vector in base axes (world-fixed convention).
            rotation_error = pin.log3(target.rotation @ current.rotation.T)
            error = np.concatenate([position_error, rotation_error])
            p_err, r_err = float(np.linalg.norm(position_error)), float(np.linalg.norm(rotation_error))
            # Arms with fewer than six joints trade rotation for position, never the other way.
            rotation_share = 1e-3 if position_first else 0.1
            if best is None or p_err + rotation_share * r_err < best.position_error + rotation_share * best.rotation_error:
                best = IKResult(q.copy(), False, p_err, r_err, iteration)
            if p_err < position_tolerance and r_err < rotation_tolerance:
                return IKResult(q.copy(), True, p_err, r_err, iteration)
            if iteration == max_iterations:
                break
            jacobian_world = pin.computeFrameJacobian(self.model, self.data, self._q_full, self._tcp_id, pin.LOCAL_WORLD_ALIGNED)[
                :, self._v_index
            ]
            rot_base_t = base.rotation.T
            jacobian = np.vstack([rot_base_t @ jacobian_world[:3], rot_base_t @ jacobian_world[3:]])
            if position_first:
                if p_err < position_tolerance and iteration and float(np.linalg.norm(last_step)) < STATIONARY_STEP:
                    return IKResult(q.copy(), True, p_err, r_err, iteration)
                step = last_step = self._position_first_step(jacobian, error, target.rotation, damping)
            else:
                jjt = jacobian @ jacobian.T + damping * np.eye(6)
                step = jacobian.T @ np.linalg.solve(jjt, error)
            if nullspace_gain and self.arm.dof > 6:
                # The exact null space (pseudo-inverse), not the damped one: the damped projector
                # leaks into the task, and on 7-DoF arms the error then stalled near 1e-6, so
                # reachable poses were reported unreachable.
                projector = np.eye(self.arm.dof) - np.linalg.pinv(jacobian) @ jacobian
                step += projector @ (nullspace_gain * (self.home - q))
            q = np.clip(q + step, self.lower, self.upper)
        return best

    def _position_first_step(self, jacobian: np.ndarray, error: np.ndarray, target_rotation: np.ndarray, damping: float) -> np.ndarray:
        """A joint step that reduces the position error, and the weighted rotation error (tilt of
        the approach axis before yaw, in the target TCP's axes) only within what leaves the
        position alone: the null space of the position rows."""
        position_rows, position_error = jacobian[:3], error[:3]
        weights = np.array([TILT_WEIGHT, TILT_WEIGHT, YAW_WEIGHT])
        rotation_rows = weights[:, None] * (target_rotation.T @ jacobian[3:])
        rotation_error = weights * (target_rotation.T @ error[3:])
        step = position_rows.T @ np.linalg.solve(position_rows @ position_rows.T + damping * np.eye(3), position_error)
        null = np.eye(self.arm.dof) - np.linalg.pinv(position_rows) @ position_rows
        projected = rotation_rows @ null
        # The rotation the arm cannot make leaves near-zero singular values here: damp them hard.
        secondary = projected.T @ np.linalg.solve(
            projected @ projected.T + SECONDARY_DAMPING * np.eye(3), rotation_error - rotation_rows @ step
        )
        step = step + null @ secondary
        norm = float(np.linalg.norm(step))
        return step if norm <= MAX_STEP else step * (MAX_STEP / norm)


class RobotKinematics:
    """Kinematics of every arm of a robot, sharing one Pinocchio model."""

    def __init__(self, spec: RobotSpec, urdf_path: Path | None = None, model: pin.Model | None = None):
        """From the URDF, or sharing an already built `model` of it."""
        self.spec = spec
        self.model = model if model is not None else pin.buildModelFromUrdf(str(urdf_path))
        rest = rest_configuration(self.model, spec)
        self.arms = [ArmKinematics(self.model, arm, rest) for arm in spec.arms]

    def with_spec(self, spec: RobotSpec) -> RobotKinematics:
        """The same robot with the arms (home, limits) as `spec` has them, without parsing the URDF again."""
        return RobotKinematics(spec, model=self.model)
