"""identboard's browser application (viser)."""
