"""The ``vlm-case`` command line."""
