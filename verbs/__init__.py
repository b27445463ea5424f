"""One module per headless verb; see cli.py."""
