"""Silences gymnasium-robotics' import-time notice about its Adroit envs' rewards (printed to stderr from
its entry in ``farama_notifications``): none of it concerns the Fetch tasks, and it opened every command's
output. Imported before gymnasium-robotics."""

try:
    import farama_notifications

    farama_notifications.notifications.pop("gymnasium_robotics", None)
except ImportError:  # gymnasium-robotics prints nothing without it either
    pass
