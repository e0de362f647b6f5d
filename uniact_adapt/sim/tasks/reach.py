"""Where an arm can work top-down over the table, from its geometry alone.

A tabletop task places its objects in a rectangle of the table (`Region`) where the scripted
expert's top-down motions work: from home, the TCP points straight down at the transfer height
over every object centre, with the finger yaw turned up to 45 degrees either way (a cube is
gripped at the yaw nearest the arm's own), and descends to the grasp height on the same branch.
`top_down_reach` finds that set with Pinocchio IK on a grid of the table, each cell warm-started
from a neighbour's solution (as the expert's straight paths warm-start every tick), keeps the
largest rectangle of it in front of the arm (capped at `MAX_REGION`, centred as near the home TCP
as it allows), and checks the rectangle's corners with the expert's own straight paths from home.
No robot is named anywhere: a new arm gets its region the way the templates would.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uniact_adapt.robot.gripper import gripper_opening
from uniact_adapt.robot.kinematics import ArmKinematics, RobotKinematics, rest_configuration
from uniact_adapt.robot.spec import RobotSpec
from uniact_adapt.sim.tasks.tabletop import Region
from uniact_adapt.sim.tasks.top_down import GRASP_HEIGHT, TRANSFER_HEIGHT
from uniact_adapt.sim.waypoints import ArmGoal, ExpertCommand, Waypoint, finger_yaw, follow_waypoints, top_down_rotation

GRID_STEP = 0.025  # m between the object centres tried
YAW_TURNS = (-math.pi / 4, 0.0, math.pi / 4)  # finger yaw relative to the arm's own at home
POSITION_TOLERANCE = 1e-3  # m: a top-down pose counts as reached within this...
ROTATION_TOLERANCE = 1e-2  # ...and this (rad)
# Arms with fewer than six joints: the approach axis within this of vertical (rad) is top-down
# enough (the IK meets the position first, then tilt, then yaw; kinematics.py).
MAX_TILT = math.radians(20)
# Largest joint change between neighbouring solutions (2.5 cm apart: grid neighbours, or steps of
# the descent from the transfer to the grasp height): more means the IK switched branch (a wrist
# flip), which the expert's straight paths cannot do. A small arm's joints turn far over a
# descent, so the descent is followed in steps rather than judged end to end.
BRANCH_JUMP = 0.6
DESCENT_STEPS = 4
# The largest computed region (along the arm's forward axis, across it): the AIRBOT main job's,
# which 100 demonstrations cover; over the templates' largest, three times the area, a head
# memorized its demonstrations instead (docs/your-own-robot.md).
MAX_REGION = (0.16, 0.24)
# Object centres nearer the base than this (m, along the arm's forward axis) are not used: the
# arm's own links stand there (the nearest template region starts at 0.13 m).
MIN_FORWARD = 0.12
REACH_SAMPLES = 2000


@dataclass(frozen=True)
class TopDownReach:
    """What one arm can serve top-down: the object region (None when there is none), the farthest
    horizontal TCP distance from the base it reaches top-down at the transfer height, and the
    grid it was measured on."""

    region: Region | None
    reach: float
    cells: int  # grid cells served at every yaw turn
    grid_step: float = GRID_STEP


def base_in_world(spec: RobotSpec, arm: ArmKinematics) -> tuple[np.ndarray, np.ndarray]:
    """World position and rotation of the arm's base frame (the spec's base pose ∘ the URDF)."""
    root_rotation = pin.rpy.rpyToMatrix(*spec.base_pose.rpy)
    position, rotation = arm.base_placement()
    return np.asarray(spec.base_pose.xyz) + root_rotation @ position, root_rotation @ rotation


class _TopDownSolver:
    """Top-down IK of one arm for world goals (x, y, height, finger yaw)."""

    def __init__(self, spec: RobotSpec, kinematics: RobotKinematics, arm_index: int):
        self.arm = kinematics.arms[arm_index]
        self.base_position, self.base_rotation = base_in_world(spec, self.arm)
        position, rotation = self.arm.fk(self.arm.home)
        self.home_tcp = self.base_position + self.base_rotation @ position
        self.home_yaw = finger_yaw(self.base_rotation @ rotation)

    def goal(self, xy, height: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        world = np.array([xy[0], xy[1], height], dtype=float)
        return self.base_rotation.T @ (world - self.base_position), self.base_rotation.T @ top_down_rotation(yaw)

    def solve(self, xy, height: float, yaw: float, q_init: np.ndarray) -> np.ndarray | None:
        position, rotation = self.goal(xy, height, yaw)
        result = self.arm.ik(position, rotation, q_init, max_iterations=60, position_tolerance=1e-4, rotation_tolerance=1e-3)
        return result.q if self.reached(result.q, position, rotation) else None

    def descend(self, xy, yaw: float, q_transfer: np.ndarray) -> np.ndarray | None:
        """The grasp-height solution reached from the transfer-height one down a straight descent
        on the same branch, or None."""
        q = q_transfer
        for height in np.linspace(TRANSFER_HEIGHT, GRASP_HEIGHT, DESCENT_STEPS + 1)[1:]:
            q_next = self.solve(xy, float(height), yaw, q)
            if q_next is None or float(np.abs(q_next - q).max()) >= BRANCH_JUMP:
                return None
            q = q_next
        return q

    def reached(self, q: np.ndarray, position: np.ndarray, rotation: np.ndarray) -> bool:
        """Whether joints q put the TCP at a top-down goal (base frame) closely enough: the pose
        within the tolerances, or for an arm with fewer than six joints, which points its approach
        axis down as well as it can, the position and the approach axis within MAX_TILT."""
        reached_position, reached_rotation = self.arm.fk(q)
        if np.linalg.norm(reached_position - position) >= POSITION_TOLERANCE:
            return False
        if self.arm.arm.dof >= 6:
            return float(np.linalg.norm(pin.log3(rotation @ reached_rotation.T))) < ROTATION_TOLERANCE
        return math.acos(min(1.0, float(reached_rotation[:, 2] @ rotation[:, 2]))) < MAX_TILT

    def local_x(self, xy) -> float:
        """How far a table point lies in front of the arm base: along world +x, where the tasks and
        the cameras look (a new arm's base is turned to face it, `placement.place_arm`)."""
        return float(np.asarray(xy)[0] - self.base_position[0])


def _sampled_reach(solver: _TopDownSolver) -> float:
    """Horizontal distance from the base of the farthest TCP among random postures (grid bound)."""
    arm = solver.arm
    rng = np.random.default_rng(0)
    samples = rng.uniform(arm.lower, arm.upper, size=(REACH_SAMPLES, arm.arm.dof))
    tcps = np.stack([solver.base_position + solver.base_rotation @ arm.fk(q)[0] for q in samples])
    return float(np.linalg.norm(tcps[:, :2] - solver.base_position[:2], axis=1).max())


def _served_cells(solver: _TopDownSolver, xs: np.ndarray, ys: np.ndarray, yaw: float, allowed: np.ndarray) -> np.ndarray:
    """Grid cells (ix, iy) over which the TCP points down at the transfer height with this finger
    yaw and descends to the grasp height on the same branch, flooding out from the home TCP
    through the `allowed` cells."""
    served = np.zeros((len(xs), len(ys)), dtype=bool)
    start = (int(np.abs(xs - solver.home_tcp[0]).argmin()), int(np.abs(ys - solver.home_tcp[1]).argmin()))
    q = solver.solve((xs[start[0]], ys[start[1]]), TRANSFER_HEIGHT, yaw, solver.arm.home)
    if q is None:
        return served
    solutions = {start: q}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        q_transfer = solutions[cell]
        served[cell] = solver.descend((xs[cell[0]], ys[cell[1]]), yaw, q_transfer) is not None
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            neighbour = (cell[0] + dx, cell[1] + dy)
            if not (0 <= neighbour[0] < len(xs) and 0 <= neighbour[1] < len(ys)) or neighbour in solutions or not allowed[neighbour]:
                continue
            q_next = solver.solve((xs[neighbour[0]], ys[neighbour[1]]), TRANSFER_HEIGHT, yaw, q_transfer)
            if q_next is not None and float(np.abs(q_next - q_transfer).max()) < BRANCH_JUMP:
                solutions[neighbour] = q_next
                queue.append(neighbour)
    return served


def largest_rectangle(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """The largest all-True axis-aligned block of a boolean grid, as (i0, i1, j0, j1) inclusive
    (largest by spanned area, (i1 - i0) * (j1 - j0)); None when the grid has no True cell."""
    best, best_area = None, -1.0
    heights = np.zeros(mask.shape[1], dtype=int)
    for i in range(mask.shape[0]):
        heights = np.where(mask[i], heights + 1, 0)
        stack: list[int] = []  # column indices with increasing heights
        for j in range(len(heights) + 1):
            height = heights[j] if j < len(heights) else 0
            while stack and heights[stack[-1]] >= height:
                top = stack.pop()
                left = stack[-1] + 1 if stack else 0
                rows, cols = heights[top], j - left
                # Spanned size, not cell count: a one-cell-wide strip spans nothing.
                area = (rows - 1) * (cols - 1) + 1e-6 * rows * cols
                if rows and area > best_area:
                    best, best_area = (i - rows + 1, i, left, j - 1), area
            stack.append(j)
    return best


def _capped(low: float, high: float, cap: float, centre: float) -> tuple[float, float]:
    """A range of at most `cap` inside [low, high], centred as near `centre` as fits."""
    if high - low <= cap:
        return low, high
    middle = min(max(centre, low + cap / 2), high - cap / 2)
    return middle - cap / 2, middle + cap / 2


def _corners_reached(solver: _TopDownSolver, kinematics: RobotKinematics, arm_index: int, region: Region, rate_hz: float) -> bool:
    """The expert's own straight paths from home reach each corner top-down, at the transfer and
    then the grasp height, with the fingers turned 45 degrees either way."""
    return all(
        _expert_path_reaches(solver, kinematics, arm_index, (x, y), solver.home_yaw + turn, rate_hz)
        for x in region.x
        for y in region.y
        for turn in (YAW_TURNS[0], YAW_TURNS[-1])
    )


def _expert_path_reaches(solver: _TopDownSolver, kinematics: RobotKinematics, arm_index: int, xy, yaw: float, rate_hz: float) -> bool:
    """The expert's straight path from home brings the TCP top-down over the world (x, y) with this
    finger yaw, at the transfer and then the grasp height."""
    home = np.concatenate([a.home for a in kinematics.arms])
    start = ExpertCommand(q=home, gripper=np.ones(len(kinematics.arms)))
    offset = sum(a.arm.dof for a in kinematics.arms[:arm_index])
    goals = []
    for height in (TRANSFER_HEIGHT, GRASP_HEIGHT):
        arm_goals = [None] * len(kinematics.arms)
        arm_goals[arm_index] = ArmGoal(*solver.goal(xy, height, yaw), 1.0)
        goals.append(Waypoint(tuple(arm_goals)))
    last = None
    for command in follow_waypoints(kinematics, start, goals, rate_hz):
        last = command
    return solver.reached(last.q[offset : offset + solver.arm.arm.dof], *solver.goal(xy, GRASP_HEIGHT, yaw))


@dataclass(frozen=True)
class TopDownSuccess:
    """How many of a region's grid goals the expert's straight paths from home reach top-down."""

    tried: int
    failed: tuple[tuple[float, float, float], ...]  # (x, y, finger yaw turn in degrees) not reached

    @property
    def fraction(self) -> float:
        return (self.tried - len(self.failed)) / self.tried if self.tried else 0.0


def _chain_bound(spec: RobotSpec, solver: _TopDownSolver) -> tuple[np.ndarray, float]:
    """The world position of the arm's first joint and a bound no posture's TCP gets farther from
    it: the distances from joint to joint (fixed for a turning joint) and to the TCP, plus each
    sliding joint's stroke (and the gripper's, should the TCP ride on a finger)."""
    arm = solver.arm
    model, data = arm.model, arm.model.createData()
    q = rest_configuration(model, spec)
    joints = [model.getJointId(name) for name in arm.arm.joints]
    for joint, value in zip(joints, arm.home):
        q[model.joints[joint].idx_q] = value
    pin.forwardKinematics(model, data, q)
    root_rotation = pin.rpy.rpyToMatrix(*spec.base_pose.rpy)
    points = [np.asarray(spec.base_pose.xyz) + root_rotation @ data.oMi[joint].translation for joint in joints]
    points.append(solver.home_tcp)
    bound = sum(float(np.linalg.norm(b - a)) for a, b in zip(points, points[1:]))
    bound += sum(
        high - low for joint, low, high in zip(joints, arm.lower, arm.upper) if model.joints[joint].shortname().startswith("JointModelP")
    )
    gripper = arm.arm.gripper
    if gripper is not None:
        bound += sum(abs(o - c) for o, c in zip(gripper.open, gripper.closed))
    return points[0], bound


def top_down_success(
    spec: RobotSpec, kinematics: RobotKinematics, arm_index: int, region: Region, points_per_side: int = 5
) -> TopDownSuccess:
    """The expert's straight paths from home to a `points_per_side` x `points_per_side` grid over
    the region (corners included), at each finger yaw turn, descending to the grasp height."""
    solver = _TopDownSolver(spec, kinematics, arm_index)
    first_joint, bound = _chain_bound(spec, solver)
    failed = []
    for x in np.linspace(*region.x, points_per_side):
        for y in np.linspace(*region.y, points_per_side):
            # Beyond the chain's length no path can help (and a path to it costs the most IK).
            beyond = (
                max(float(np.linalg.norm(np.array([x, y, height]) - first_joint)) for height in (TRANSFER_HEIGHT, GRASP_HEIGHT)) > bound
            )
            for turn in YAW_TURNS:
                yaw = solver.home_yaw + turn
                if beyond:
                    failed.append((round(float(x), 3), round(float(y), 3), round(math.degrees(turn))))
                    continue
                # IK straight from home settles most goals in milliseconds; only where it fails
                # (another branch, or out of reach) the expert's path, tick by tick, decides.
                q_transfer = solver.solve((x, y), TRANSFER_HEIGHT, yaw, solver.arm.home)
                if q_transfer is not None and solver.descend((x, y), yaw, q_transfer) is not None:
                    continue
                if not _expert_path_reaches(solver, kinematics, arm_index, (x, y), yaw, spec.control_rate_hz):
                    failed.append((round(float(x), 3), round(float(y), 3), round(math.degrees(turn))))
    return TopDownSuccess(points_per_side * points_per_side * len(YAW_TURNS), tuple(failed))


def top_down_reach(spec: RobotSpec, kinematics: RobotKinematics, arm_index: int = 0) -> TopDownReach:
    """The object region of one arm (see the module docstring), in world coordinates."""
    solver = _TopDownSolver(spec, kinematics, arm_index)
    bound = _sampled_reach(solver) + GRID_STEP
    xs = solver.base_position[0] + np.arange(-bound, bound + 1e-9, GRID_STEP)
    ys = solver.base_position[1] + np.arange(-bound, bound + 1e-9, GRID_STEP)
    points = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)
    # Only the table in front of the arm is searched (the flood may pass a little nearer the base).
    forward = np.array([[solver.local_x(point) for point in row] for row in points])
    served = np.ones((len(xs), len(ys)), dtype=bool)
    for turn in YAW_TURNS:
        served &= _served_cells(solver, xs, ys, solver.home_yaw + turn, forward >= MIN_FORWARD - 2 * GRID_STEP)
    if not served.any():
        return TopDownReach(None, 0.0, 0)
    reach = float(np.linalg.norm(points[served] - solver.base_position[:2], axis=1).max())
    block = largest_rectangle(served & (forward >= MIN_FORWARD))
    if block is None:
        return TopDownReach(None, reach, int(served.sum()))
    i0, i1, j0, j1 = block
    region = Region(_capped(xs[i0], xs[i1], MAX_REGION[0], solver.home_tcp[0]), _capped(ys[j0], ys[j1], MAX_REGION[1], solver.home_tcp[1]))
    # The grid's IK chains are not the expert's paths: shrink the region until they agree.
    for _ in range(10):
        if _corners_reached(solver, kinematics, arm_index, region, spec.control_rate_hz):
            break
        region = Region(
            (region.x[0] + GRID_STEP / 2, region.x[1] - GRID_STEP / 2), (region.y[0] + GRID_STEP / 2, region.y[1] - GRID_STEP / 2)
        )
        if region.x[0] >= region.x[1] or region.y[0] >= region.y[1]:
            return TopDownReach(None, reach, int(served.sum()))
    else:
        return TopDownReach(None, reach, int(served.sum()))
    rounded = Region(tuple(round(float(v), 3) for v in region.x), tuple(round(float(v), 3) for v in region.y))
    return TopDownReach(rounded, round(reach, 3), int(served.sum()))


def reaches_top_down(spec: RobotSpec, kinematics: RobotKinematics, arm_index: int, points) -> list[bool]:
    """Whether the arm points its TCP straight down at each world (x, y) at the transfer and the
    grasp height, at its own finger yaw (for tasks whose objects stand at fixed places)."""
    solver = _TopDownSolver(spec, kinematics, arm_index)
    reached = []
    for xy in points:
        q = solver.solve(xy, TRANSFER_HEIGHT, solver.home_yaw, solver.arm.home)
        reached.append(q is not None and solver.solve(xy, GRASP_HEIGHT, solver.home_yaw, q) is not None)
    return reached


class RobotGeometry:
    """What tasks may ask of a robot, measured from its spec and URDF: per arm, the top-down
    object region (or the one `task.yaml` sets), the reach and the gripper's opening. Regions
    are computed on first use only (seconds per arm)."""

    def __init__(self, spec: RobotSpec, kinematics: RobotKinematics, region_override: Region | None = None):
        self.spec, self.kinematics = spec, kinematics
        self._override = region_override
        self._reach: dict[int, TopDownReach] = {}

    @property
    def arm_count(self) -> int:
        return len(self.spec.arms)

    def top_down(self, arm_index: int = 0) -> TopDownReach:
        if arm_index not in self._reach:
            self._reach[arm_index] = top_down_reach(self.spec, self.kinematics, arm_index)
        return self._reach[arm_index]

    def region(self, arm_index: int = 0) -> Region | None:
        """Where a one-arm tabletop task puts its objects: task.yaml's `object_region` if set."""
        if arm_index == 0 and self._override is not None:
            return self._override
        return self.top_down(arm_index).region

    def no_region_reason(self, arm_index: int = 0) -> str:
        arm = self.spec.arms[arm_index]
        reach = _sampled_reach(_TopDownSolver(self.spec, self.kinematics, arm_index))
        return (
            f"arm {arm.name!r} cannot point its TCP straight down {TRANSFER_HEIGHT} m above the table, and then at the grasp "
            f"height, at its finger yaw +-45 degrees anywhere at least {MIN_FORWARD} m in front of its base (its TCP reaches "
            f"{reach:.2f} m from the base in any posture); check home, base_pose and that tcp_frame's z is the approach "
            f"direction in robot.yaml"
        )

    def opening(self, arm_index: int = 0) -> float | None:
        return gripper_opening(self.kinematics, arm_index)

    def reaches(self, arm_index: int, points) -> list[bool]:
        return reaches_top_down(self.spec, self.kinematics, arm_index, points)
