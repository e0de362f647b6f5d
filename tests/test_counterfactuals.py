"""Counterfactual instructions of the goal-position term: cube colours read from the image, another cube named."""

from __future__ import annotations

import torch

from uniact_adapt.pretraining.counterfactuals import PALETTE, counterfactual_goals, episode_object_colours
from uniact_adapt.sim.tasks import get_task
from uniact_adapt.sim.tasks.tabletop import COLOURS


def test_cube_colours_are_read_at_their_places_whatever_the_brightness():
    size = 32
    image = torch.full((1, 3, size, size), 128, dtype=torch.uint8)  # grey table
    places = {"red": (4, 6, 1.0), "cyan": (20, 25, 0.45), "yellow": (28, 10, 0.7)}  # row, column, brightness
    for name, (row, column, brightness) in places.items():
        image[0, :, row - 1 : row + 2, column - 1 : column + 2] = (torch.tensor(COLOURS[name][:3]) * 255 * brightness).to(torch.uint8)[
            :, None, None
        ]

    def position(row: int, column: int) -> list[float]:
        return [(column + 0.5) / size * 2 - 1, (row + 0.5) / size * 2 - 1]

    # TCP slot, the three cubes, an empty slot, a slot outside the image.
    pixels = torch.tensor([[[0.0, 0.0, 1.0], *[[*position(r, c), 1.0] for r, c, _ in places.values()], [0.1, 0.1, 0.0], [1.5, 0.0, 1.0]]])
    colours = episode_object_colours(image, pixels, tcp_slots=1)
    assert colours.tolist() == [[PALETTE.index("red"), PALETTE.index("cyan"), PALETTE.index("yellow"), -1, -1]]


def test_counterfactuals_name_another_cube_in_view_that_the_instruction_does_not_mention():
    red, blue, green = (PALETTE.index(c) for c in ("red", "blue", "green"))
    instructions = ["lift the red cube", "stack the red cube on the blue cube", "lift the red cube", "pick up the cube"]
    colours = torch.tensor([[red, blue, -1], [red, blue, green], [red, -1, -1], [red, blue, -1]])
    for seed in range(5):
        changed, named = counterfactual_goals(instructions, colours, torch.Generator().manual_seed(seed))
        # The stacking cube is swapped for the one cube not named (never the base cube); with no
        # other cube in view, or no colour word, the instruction stays and names slot 0.
        assert changed == ["lift the blue cube", "stack the green cube on the blue cube", "lift the red cube", "pick up the cube"]
        assert named.tolist() == [1, 2, 0, 0]
    assert counterfactual_goals(["lift the red cube"] * 40, torch.tensor([[red, blue, green]] * 40), torch.Generator().manual_seed(0))[
        1
    ].unique().tolist() == [1, 2]


def test_the_cubes_a_task_can_name_are_its_cubes_not_its_trays_or_squares():
    assert {name: get_task(name).nameable_cubes("easy") for name in ("lift", "stack_colors", "push", "pick_place", "stack_cube")} == {
        "lift": 2,
        "stack_colors": 3,
        "push": 2,
        "pick_place": 2,
        "stack_cube": 0,
    }
