task: stack_cube
variant: easy
# The object region this template's benchmarks were measured with, found by hand with the expert's
# top-down paths from home (tests/test_tasks_multi.py re-checks its corners); remove it to use the
# region computed from the arm's geometry (`uniact-adapt check` prints both).
# The Z1's wrist pitch (+-87 degrees) allows a vertical gripper only close in.
object_region: {x: [0.13, 0.28], y: [-0.16, 0.16]}
