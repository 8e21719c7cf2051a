"""host.tools: the library behind the commands (callable from a notebook, no argparse)."""
