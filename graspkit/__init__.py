"""graspkit: multilevel contact-level grasp synthesis (Hang, Stork, Pokorny, Kragic, ICRA 2014)."""

__version__ = "0.1.0"
