"""The smallest complete service: copy it to start a new one (see __main__.py)."""
