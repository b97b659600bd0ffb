"""ndo-simarm: a simulated 3-link arm with three MIT-mode motors, on any python-can bus."""
