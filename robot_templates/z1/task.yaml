task: stack_cube
variant: easy
