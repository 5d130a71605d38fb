"""Safety filters: each builds one QP per control step and interprets its verified answer."""
