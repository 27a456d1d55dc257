"""The experiment page (static files, no Python): shipped as package data of the server,
``regrow.server.web``, so an installed server finds it through ``importlib.resources``."""
