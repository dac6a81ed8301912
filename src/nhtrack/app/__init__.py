"""The applications: the CLI, the paper reproduction, figures, named scenarios."""
