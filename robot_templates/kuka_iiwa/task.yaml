task: pick_place
variant: easy
# The object region this template's benchmarks were measured with, found by hand with the expert's
# top-down paths from home (tests/test_tasks_multi.py re-checks its corners); remove it to use the
# region computed from the arm's geometry (`uniact-adapt check` prints both).
object_region: {x: [0.45, 0.7], y: [-0.2, 0.2]}
