"""``python -m nhtrack ...``: the same CLI as the ``nhtrack`` console script."""
import sys

from .app.cli import program

if __name__ == "__main__":
    sys.exit(program())
