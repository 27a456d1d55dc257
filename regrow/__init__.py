"""The ``regrow`` command line: one entry point for the server, workers and users."""
