"""host.cli: thin argparse command modules, one per subcommand (host/__main__.py dispatches)."""
