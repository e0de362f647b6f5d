task: transport_pen
variant: easy
