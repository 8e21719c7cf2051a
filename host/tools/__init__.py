"""The host tools as a library a notebook can call without argparse."""
