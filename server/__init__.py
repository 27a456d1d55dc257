"""regrow server: stores experiments, the run queue, iteration records, region
snapshots and artifacts; it never runs training. ``create_app`` builds the app."""
