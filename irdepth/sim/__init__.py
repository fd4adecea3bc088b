"""The rig simulator."""
