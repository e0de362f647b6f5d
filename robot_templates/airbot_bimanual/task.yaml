task: transport_pen
variant: easy
# The bimanual experts take 255-275 control steps (benchmarks/results/expert_success.json), so the
# single-arm default of 300 would leave a learned policy almost no slack.
max_steps: 450
