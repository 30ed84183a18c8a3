"""``python -m evaluation`` and the ``spd-eval`` script run the ``spd-eval`` command.

:func:`main` imports :mod:`evaluation.cli` itself, so that Ctrl-C even while that
import runs ends with one line and exit code 130, never a traceback.
"""

import sys


def main() -> int:
    """Run ``spd-eval`` with ``sys.argv``; its exit code."""
    try:
        from evaluation.cli import main as cli_main
    except KeyboardInterrupt:
        sys.stderr.write("spd-eval: interrupted\n")
        return 130
    return cli_main()


# The guard matters: worker processes started by spawn (Dask's nanny, loky)
# re-import the main module and must not run the command again.
if __name__ == "__main__":
    sys.exit(main())
