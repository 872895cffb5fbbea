"""python -m export.adapt (export/adapt/command.py)."""
from export.adapt.command import main

if __name__ == "__main__":
    main()
