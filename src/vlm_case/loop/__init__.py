"""The closed loop: simulator, context, envelope and controller composed into episodes."""
