# The BC-alone baseline (robohorizon_nodes/act/bc_agent.py: BCConfig holds every default and its reason).
presets:
  cpu: {}
  # Unit tests: a small network.
  tiny:
    hidden: [32, 32]
