"""The ``replay`` command: the only place that renders with rich."""
