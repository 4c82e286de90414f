"""The built-in world files, installed as the data package ``uncertnav_env.worlds`` (see pyproject.toml)."""
