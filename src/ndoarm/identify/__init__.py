"""Identification on the arm (friction: docs/controller.md 5.6)."""
