"""Controllers: the reference pure-pursuit controller (the MPCs arrive with their issue)."""
