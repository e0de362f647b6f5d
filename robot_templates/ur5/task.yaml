task: pick_place
variant: easy
